"""Distance advantage (Ericson, Pedro, Jensfelt, "Information Gain Is Not All
You Need", arXiv:2504.01980, 2025): prefer frontiers near the robot but far
from the rest of the free space around it, so that a dead end is finished
before the robot leaves it.

    Adv(f) = mean over v in S of d(f, v) - d(robot, f),  argmax over f

S = reachable free cells within Chebyshev distance ``radius`` of the robot,
every ``stride``-th cell in x and y (the mean barely moves; the cost does);
f = a frontier's goal cell; d = the Dijkstra path of :mod:`.base` (8-connected,
weighted by the wall-comfort cost), one search per candidate, stopped once S
is settled (:func:`~.kernels.mean_distance`). Only the ``candidates``
frontiers nearest by path are scored. Differences from the authors' minimal
reproduction: candidates are the frontier clusters' goals (theirs: decimated
frontier cells, no clustering), d is 8-connected and cost-weighted (theirs:
4-connected BFS), and the robot replans every ``replan_every`` actions.

On this project's flats it does not beat nearest frontier by the authors'
~16 %. On flat:validation:16 (known poses), both tuned on grids that include
replanning at every action (as the authors do), its total path to 95 % is
392 m against nearest's 364 m (+7.6 %; both chose replan 1). In the first
tune (replan 2-5 only) it was 403 against 400 m. ``experiments/da_vs_nearest.py``
tried the two differences from the authors' setting that are cheap to undo,
against that first tune: replanning at every action made it 2.8 % shorter
than nearest at replan 2; their 4.5 m LiDAR instead of our 10 m made it
3.4 % longer; a 15 m radius (their 60 cells at 0.25 m) was longer than 3 m
in the first sweep. What is left, not measured here: our
apartments are small (about 60 m2, rooms off a hall, most of a room seen from
its door) where their office floor takes ~1600 m to explore, so finishing a
dead end first saves little; the candidates here are one goal per frontier
cluster, not every frontier cell; and the figure is the path to 95 %, theirs
the path to no reachable frontier.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from curiosity_mapper.actors.planners.base import FrontierPlanner, PlannerConfig
from curiosity_mapper.actors.planners.kernels import mean_distance
from curiosity_mapper.common.config import param


@dataclass
class DistanceAdvantageConfig(PlannerConfig):
    radius: float = param(3.0, "S: reachable free cells within this Chebyshev distance, m")
    candidates: int = param(12, "K: only the K frontiers nearest by path are scored")
    stride: int = param(3, "S is subsampled to every n-th cell in x and y")


def reference_cells(view, radius: float, stride: int) -> np.ndarray:
    """S as a mask: reachable cells within ``radius`` (Chebyshev) of the robot,
    on a lattice of every ``stride``-th cell anchored at the robot."""
    iy, ix = view.robot
    r = int(math.ceil(radius / view.resolution))
    h, w = view.dist.shape
    mask = np.zeros((h, w), dtype=bool)
    ys = np.arange(iy - (r // stride) * stride, iy + r + 1, stride)
    xs = np.arange(ix - (r // stride) * stride, ix + r + 1, stride)
    ys, xs = ys[(ys >= 0) & (ys < h)], xs[(xs >= 0) & (xs < w)]
    mask[np.ix_(ys, xs)] = True
    return mask & np.isfinite(view.dist)


class DistanceAdvantage(FrontierPlanner):
    """argmax Adv(f) over the K nearest frontiers."""

    Config = DistanceAdvantageConfig

    def costs(self, frontiers, view, pose):
        c, res = self.cfg, view.resolution
        targets = reference_cells(view, c.radius, c.stride)
        nearest = sorted(range(len(frontiers)), key=lambda i: frontiers[i].distance)
        out = [math.inf] * len(frontiers)
        for i in nearest[: c.candidates]:
            gy, gx = frontiers[i].goal
            mean, reached = mean_distance(view.cost, gy, gx, targets)
            if reached:
                out[i] = -(mean - view.dist[gy, gx]) * res  # lowest wins: -Adv, metres
            else:  # S is empty (the robot's cell alone is unreachable): the nearest
                out[i] = frontiers[i].distance
        return out
