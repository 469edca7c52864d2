"""A learned frontier chooser: the classical planners' shared frontier
machinery (:mod:`curiosity_mapper.actors.planners.base`: candidates,
Dijkstra paths, blacklist, pure pursuit), with the choice among
the candidates made by a score over per-candidate features instead of a
hand-written rule.

Each replan describes every candidate frontier by :data:`FEATURES`
(:func:`candidate_features`); a scorer maps the ``(n, F)`` array to ``n``
scores and the highest wins. :class:`LinearScorer` is ``phi @ w``: with
``w`` = 1 on ``log_gain`` and ``-decay`` on ``path_m`` it is information
gain per metre (``info_gain``'s rule) but for the gain's 0.01 m2 floor,
which is where a search over ``w`` starts.

The features see only what the planners see: the SLAM map, the SLAM pose
and the candidates. Beyond gain and path they describe what a greedy rule
ignores: how a candidate lies among the others (a pocket left now is a trip
back later), how far it turns the robot, and whether it is the goal already
being driven to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from curiosity_mapper.actors.explorer.planning import MERGES, cropped_planning_map, merged_map
from curiosity_mapper.actors.explorer.sweep import REACHED_M, viewpoints
from curiosity_mapper.actors.planners.base import FrontierPlanner, PlannerConfig
from curiosity_mapper.actors.planners.kernels import visible_unknown
from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.occupancy import KNOWN

FEATURES = (
    "log_gain",  # log(0.01 + unknown m2 a scan from the goal would see)
    "path_m",  # Dijkstra path metres to the goal
    "log_size",  # log(1 + frontier length, m)
    "extra_path_m",  # path_m minus the nearest candidate's
    "straightness",  # straight-line / path distance, 1: no detour
    "heading_cos",  # cos of the turn from the robot's heading to the goal
    "current_goal",  # 1 for the goal already being driven to
    "isolation_m",  # straight metres to the nearest other candidate (capped)
    "advantage_m",  # mean straight metres to the other candidates - path_m
    "gain_share",  # this gain / all candidates' gain
)
ISOLATION_CAP = 10.0  # m; also the value for a lone candidate
GAIN_FLOOR = 0.01  # m2 (4 cells at 5 cm): log of a zero gain stays finite


def candidate_features(
    gains_m2: np.ndarray,
    path_m: np.ndarray,
    size_m: np.ndarray,
    goals_xy: np.ndarray,
    pose: np.ndarray,
    current_goal_xy: tuple[float, float] | None,
) -> np.ndarray:
    """The ``(n, len(FEATURES))`` float64 array for ``n`` candidates."""
    n = len(path_m)
    phi = np.zeros((n, len(FEATURES)))
    if n == 0:
        return phi
    delta = goals_xy - pose[None, :2]
    straight = np.hypot(delta[:, 0], delta[:, 1])
    bearing = np.arctan2(delta[:, 1], delta[:, 0])
    phi[:, 0] = np.log(gains_m2 + GAIN_FLOOR)
    phi[:, 1] = path_m
    phi[:, 2] = np.log1p(size_m)
    phi[:, 3] = path_m - path_m.min()
    phi[:, 4] = np.minimum(straight / np.maximum(path_m, 0.1), 1.0)
    phi[:, 5] = np.cos(bearing - pose[2])
    if current_goal_xy is not None:
        near = np.hypot(goals_xy[:, 0] - current_goal_xy[0], goals_xy[:, 1] - current_goal_xy[1])
        phi[:, 6] = near < 0.5
    if n > 1:
        pair = np.hypot(*(goals_xy[:, None, :] - goals_xy[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(pair, np.inf)
        phi[:, 7] = np.minimum(pair.min(axis=1), ISOLATION_CAP)
        np.fill_diagonal(pair, 0.0)
        phi[:, 8] = pair.sum(axis=1) / (n - 1) - path_m
    else:
        phi[:, 7] = ISOLATION_CAP
    phi[:, 9] = gains_m2 / max(float(gains_m2.sum()), 1e-9)
    return phi


class LinearScorer:
    """score = phi @ weights (highest wins)."""

    def __init__(self, weights) -> None:
        self.weights = np.asarray(weights, dtype=np.float64)
        if self.weights.shape != (len(FEATURES),):
            raise ValueError(f"expected {len(FEATURES)} weights ({', '.join(FEATURES)})")

    def __call__(self, phi: np.ndarray) -> np.ndarray:
        return phi @ self.weights


def info_gain_weights(decay: float) -> np.ndarray:
    """The weights under which :class:`LinearScorer` ranks as info-gain with ``decay``."""
    w = np.zeros(len(FEATURES))
    w[FEATURES.index("log_gain")] = 1.0
    w[FEATURES.index("path_m")] = -decay
    return w


@dataclass
class ChooserConfig(PlannerConfig):
    scan_range: float = param(10.0, "the simulated scan's range for the gain, m (the LiDAR's)")
    rays: int = param(90, "rays in the simulated scan")
    # The path is planned on the SLAM map; a pose estimate a few cm off puts
    # the robot's true disc against a wall the map keeps 0.35 m away, and one
    # action drives up to 0.2 m. The collision monitor (actors/safety.py)
    # checks the action's whole arc against the latest scan, and steers round
    # what the path would meet rather than stopping before it.
    safety_keep: float = param(
        0.3, "the follower's collision monitor: metres every scan point keeps (0: off)"
    )
    # Planning at 10 cm instead of the SLAM grid's 5 cm quarters the cells
    # the distance transform, Dijkstra and the gains' rays cross
    # (actors/explorer/planning.py: merge_counts keeps every wall).
    merge: int = param(1, "SLAM cells merged into one planning cell, each side (1 or 2)")
    # Progress is measured along the planned path, so a replan that finds the
    # way the robot was taking shut (a gap that was a gap between beams) and
    # plans the long way round looks like no progress: 25 actions later the
    # goal was blacklisted while the robot drove the detour, and with it went
    # the last frontier of a room (flat:138 under the RBPF stopped at 84 %).
    detour: float = param(
        0.5,
        "a replan whose path to the kept goal is this much longer than any before "
        "restarts the goal's patience (the map shut the way), m (0: never)",
    )

    # actors/explorer/sweep.py: the gaps an 80-beam scan leaves between its
    # beams are no frontier of min_frontier_size, and the env's explored
    # stop ends the run 30 actions after its own detector finds none.
    sweep: float = param(
        0.0,
        "once no frontier is left, drive to where a scan would see at least this many m2 "
        "of the map's gaps between beams (0: stop)",
    )

    def __post_init__(self) -> None:
        if self.sweep < 0:
            raise ConfigError(f"sweep must be >= 0 m2, got {self.sweep}")
        if self.merge not in MERGES:
            raise ConfigError(f"merge must be one of {MERGES}, got {self.merge}")


class Chooser(FrontierPlanner):
    """The candidate with the highest ``scorer(features)``."""

    Config = ChooserConfig

    def __init__(self, map_fn, cfg=None, beams: int = 80, scorer=None, monitor=None) -> None:
        self.monitor = monitor  # a CollisionMonitor (actors/safety.py) or None; before
        super().__init__(map_fn, cfg, beams)  # the base's __init__, which resets
        self.map_fn = merged_map(map_fn, self.cfg.merge, self.cfg.free_threshold)
        self.scorer = scorer or LinearScorer(info_gain_weights(0.1))

    def reset(self) -> None:
        super().reset()
        self.longest = 0.0  # the longest path planned to the current goal, m
        self.sweeping: tuple[float, float] | None = None  # the viewpoint driven to
        self.reached: list[tuple[float, float]] = []  # viewpoints come near
        self.swept_dry: int | None = None  # the known cells of a sweep that found none
        self._view = None  # the planning map of the replan under way
        if self.monitor is not None:
            self.monitor.reset()

    def _replan(self, pose: np.ndarray) -> None:
        super()._replan(pose)
        if self.goal_xy is None or len(self._path_left) == 0:
            return
        length = float(self._path_left[0])
        if math.isinf(self.best_distance):  # a new goal
            self.longest = length
        elif self.cfg.detour > 0 and length > self.longest + self.cfg.detour:
            self.best_distance, self.since_progress = length, 0  # the long way round
        self.longest = max(self.longest, length)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action = super().__call__(obs)
        if self.monitor is not None:
            action = self.monitor(obs[: self.beams], action)
        return action

    def frontiers(self, grid, pose):
        """The base's frontiers, best first; none left, the sweep's viewpoints
        (``sweep`` > 0, :mod:`.sweep`)."""
        found, dist = super().frontiers(grid, pose)
        view, self._view = self._view, None  # the planning map it planned on
        if found or self.cfg.sweep <= 0:
            self.sweeping, self.swept_dry = None, None
            return found, dist
        if view is None:  # a planning_map override that does not keep it
            view = self.planning_map(grid, pose)
        if self.sweeping is not None:
            sx, sy = self.sweeping
            if math.hypot(pose[0] - sx, pose[1] - sy) < REACHED_M:
                self.reached.append(self.sweeping)
        slam = getattr(grid, "source", grid)  # a MergedGrid's SLAM grid
        known = int(slam.stats[KNOWN])  # the robot standing still: the same map
        if self.swept_dry == known:  # ... as the last sweep, which found none
            return [], dist
        found = viewpoints(view, slam, self.cfg, self.reached, self.blacklist)
        self.sweeping = view.cell_xy(found[0].goal) if found else None
        self.swept_dry = None if found else known
        return found, dist

    def planning_map(self, grid, pose):
        """The planners' map, computed on the known part of the grid only
        (kept for the sweep until :meth:`frontiers` takes it)."""
        self._view = cropped_planning_map(self, grid, pose)
        return self._view

    def gain_walls(self, view) -> np.ndarray:
        """What stops the simulated scan of a candidate's gain: the map's walls."""
        return view.walls

    def features(self, frontiers, view, pose) -> np.ndarray:
        c, res = self.cfg, view.resolution
        walls = self.gain_walls(view)
        gains = np.array(
            [
                visible_unknown(view.known, walls, f.goal[0], f.goal[1], c.rays, c.scan_range / res)
                for f in frontiers
            ],
            dtype=np.float64,
        )
        path = np.array([view.dist[f.goal] * res for f in frontiers])
        size = np.array([f.size * res for f in frontiers], dtype=np.float64)
        goals = np.array([view.cell_xy(f.goal) for f in frontiers])
        return candidate_features(gains * res * res, path, size, goals, pose, self.goal_xy)

    def costs(self, frontiers, view, pose):
        phi = self.features(frontiers, view, pose)
        if getattr(self.scorer, "reads_map", False):  # a scorer of the map round each goal
            score = self.scorer(phi, view, [f.goal for f in frontiers])
        else:
            score = self.scorer(phi)
        return list(-np.asarray(score, dtype=np.float64))  # lowest cost wins


__all__ = [
    "FEATURES",
    "Chooser",
    "ChooserConfig",
    "LinearScorer",
    "candidate_features",
    "info_gain_weights",
]
