"""Information gain per metre (after González-Baños and Latombe 2002):
utility(f) = g(f) x exp(-decay x d(robot, f)), argmax over the frontiers.

g(f) = unknown cells a simulated scan from f's goal cell would see on the
current map: ``rays`` rays, stopped by walls and ``scan_range`` (the LiDAR's
range, set by :func:`~curiosity_mapper.actors.planners.make_planner`);
unknown cells do not stop a ray (:func:`~.kernels.visible_unknown`).
d = the Dijkstra path metres of :mod:`.base`. The exponential form is
González-Baños and Latombe's A(q) exp(-lambda L(q)); their lambda is not
known, ``decay`` is tuned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from curiosity_mapper.actors.planners.base import FrontierPlanner, PlannerConfig
from curiosity_mapper.actors.planners.kernels import visible_unknown
from curiosity_mapper.common.config import param


@dataclass
class InfoGainConfig(PlannerConfig):
    decay: float = param(0.25, "lambda: utility = gain x exp(-lambda x path metres), 1/m")
    scan_range: float = param(10.0, "the simulated scan's range, m (the LiDAR's)")
    rays: int = param(90, "rays in the simulated scan")


class InfoGain(FrontierPlanner):
    """The frontier whose goal would show the most unknown cells, per metre."""

    Config = InfoGainConfig

    def costs(self, frontiers, view, pose):
        c, res = self.cfg, view.resolution
        max_cells = c.scan_range / res
        out = []
        for f in frontiers:
            gy, gx = f.goal
            gain = visible_unknown(view.known, view.walls, gy, gx, c.rays, max_cells)
            out.append(-gain * math.exp(-c.decay * view.dist[gy, gx] * res))
        return out
