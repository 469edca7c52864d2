"""What every classical frontier planner shares; a planner only ranks goals.

Every ``replan_every`` actions (and when the current path is done or was given
up) the planner takes the SLAM service's best map and the SLAM pose:

- free cells: seen, occupancy <= ``free_threshold``; walls: occupancy above
  the grid's occupied threshold;
- frontier cells: unknown cells with a free 4-neighbour, grouped over
  8-neighbours (:func:`label_frontiers`), kept when size x resolution >=
  ``min_frontier_size`` (explore_lite's 0.5 m);
- Dijkstra from the robot over free cells at least ``robot_radius +
  inflation`` from a wall (the inflated grid; cells closer than 0.5 m to a
  wall cost more, :func:`~curiosity_mapper.common.planning.navigation_cost`)
  gives each frontier its path distance (metres, weighted by that cost) and
  its goal: the frontier's reachable free neighbour nearest its centroid;
- a robot inside the inflation (a tight turn, a start near a wall, a pose
  estimate that drifted) may leave it: cells within ``inflation`` + one cell
  of it that keep ``robot_radius`` from walls are allowed at a steep price
  (:data:`ESCAPE_COST` per cell), so the path takes the shortest way out;
- the subclass's :meth:`FrontierPlanner.costs` scores the candidates (lowest
  wins); pure pursuit follows the path to the winner's goal;
- a goal that has not come closer for ``patience`` actions is blacklisted
  (closer: in a straight line, as explore_lite measures it, or along the
  planned path with ``progress = "path"``, which a detour around a wall does
  not count against), and
  a frontier whose goal lies within 0.5 m of a blacklisted one is not a
  candidate again.

Frontiers that exist but cannot be reached from where the robot is make it
turn in place (new scans, a corrected pose) and try again at every action;
after ``patience`` such actions, or with no frontier left at all, it reports
``finished`` and stands still.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numba as nb
import numpy as np

from curiosity_mapper.actors.planners.kernels import cluster_goals
from curiosity_mapper.common.config import param
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.common.planning import (
    PathFollower,
    cost_to_go,
    extract_path,
    navigation_cost,
    wall_distance,
)

ESCAPE_COST = 20.0  # per cell inside the inflation, next to the robot
TURN_IN_PLACE = np.array([0.0, 0.5], np.float32)  # raw action: stand, turn left at half rate


@dataclass
class PlannerConfig:
    """The settings every frontier planner has (each planner's config adds its own)."""

    free_threshold: float = param(0.25, "occupancy at or below which a seen cell is free")
    min_frontier_size: float = param(0.5, "frontiers shorter than this are ignored, m")
    robot_radius: float = param(0.15, "m")
    # Path cells keep robot_radius + inflation = 0.35 m from walls: the crash
    # rule is a reading <= 0.2 m, and pure pursuit cuts a 90-degree corner into
    # a door by ~0.1 m (at 0.27 m one env3 run clipped a door jamb).
    inflation: float = param(0.2, "extra clearance from walls for planned paths, m")
    replan_every: int = param(5, "actions between replans")
    patience: int = param(25, "actions without getting closer before a goal is blacklisted")
    # "path": a detour around a wall is progress; "straight" blacklisted info-gain's
    # 8.5 m path to a goal 4 m away on flat:101 and it stopped at 82 %.
    progress: str = param(
        "path",
        "closer to the goal: in a straight line (explore_lite) or along the planned path",
        choices=["straight", "path"],
    )
    lookahead: float = param(0.35, "pure pursuit lookahead, m")
    v_max: float = param(0.4, "the robot's top speed (the action's scale), m/s")
    w_max: float = param(1.0, "the robot's top turn rate (the action's scale), rad/s")


@nb.njit(cache=True, nogil=True)
def label_frontiers(mask):
    """8-connected components of ``mask``: (labels with -1 outside, count)."""
    h, w = mask.shape
    labels = np.full((h, w), -1, dtype=np.int32)
    stack = np.empty((h * w, 2), dtype=np.int32)
    count = 0
    for y in range(h):
        for x in range(w):
            if not mask[y, x] or labels[y, x] >= 0:
                continue
            labels[y, x] = count
            top = 0
            stack[0, 0], stack[0, 1] = y, x
            top = 1
            while top > 0:
                top -= 1
                cy, cx = stack[top, 0], stack[top, 1]
                for dy in range(-1, 2):
                    for dx in range(-1, 2):
                        ny, nx = cy + dy, cx + dx
                        if 0 <= ny < h and 0 <= nx < w and mask[ny, nx] and labels[ny, nx] < 0:
                            labels[ny, nx] = count
                            stack[top, 0], stack[top, 1] = ny, nx
                            top += 1
            count += 1
    return labels, count


def label_frontiers_reference(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """Plain twin of :func:`label_frontiers` (breadth-first)."""
    h, w = mask.shape
    labels = np.full((h, w), -1, dtype=np.int32)
    count = 0
    for y, x in zip(*np.nonzero(mask), strict=True):
        if labels[y, x] >= 0:
            continue
        labels[y, x] = count
        todo = deque([(y, x)])
        while todo:
            cy, cx = todo.popleft()
            for ny in range(cy - 1, cy + 2):
                for nx in range(cx - 1, cx + 2):
                    if 0 <= ny < h and 0 <= nx < w and mask[ny, nx] and labels[ny, nx] < 0:
                        labels[ny, nx] = count
                        todo.append((ny, nx))
        count += 1
    return labels, count


def frontier_cells(free: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Unknown cells with a free 4-neighbour."""
    near_free = np.zeros_like(free)
    near_free[1:, :] |= free[:-1, :]
    near_free[:-1, :] |= free[1:, :]
    near_free[:, 1:] |= free[:, :-1]
    near_free[:, :-1] |= free[:, 1:]
    return ~known & near_free


@dataclass
class Frontier:
    size: int  # cells
    centroid: tuple[float, float]  # metres
    goal: tuple[int, int]  # the free cell (iy, ix) the robot drives to
    distance: float  # metres of path to the frontier's nearest reachable neighbour
    cost: float  # the planner's score, lowest wins


def _blacklisted(x: float, y: float, blacklist) -> bool:
    # the blacklist holds goals (where the path ended), so compare goals
    return any(math.hypot(x - bx, y - by) < 0.5 for bx, by in blacklist)


def find_candidates(view, min_size: float, blacklist) -> tuple[list[Frontier], int]:
    """The frontier clusters of ``view`` at least ``min_size`` metres long,
    reachable and with a goal not within 0.5 m of a ``blacklist`` goal, in label
    order, their cost not set, and how many were too far to reach (one kernel,
    :func:`~.kernels.cluster_goals`)."""
    grid = view.grid
    labels, count = label_frontiers(frontier_cells(view.free, view.known))
    ox, oy = grid.origin
    res = grid.resolution
    cells, sx, sy, goal, near = cluster_goals(labels, count, view.dist, ox, oy, res)
    found, unreachable = [], 0
    for k in np.nonzero(cells * res >= min_size)[0]:
        if goal[k, 0] < 0:
            unreachable += 1
            continue
        if _blacklisted(ox + (goal[k, 1] + 0.5) * res, oy + (goal[k, 0] + 0.5) * res, blacklist):
            continue
        n = int(cells[k])
        centroid = (ox + (sx[k] / n + 0.5) * res, oy + (sy[k] / n + 0.5) * res)
        cell = (int(goal[k, 0]), int(goal[k, 1]))
        found.append(Frontier(n, centroid, cell, float(near[k]) * res, math.nan))
    return found, unreachable


def find_candidates_reference(view, min_size: float, blacklist) -> tuple[list[Frontier], int]:
    """Plain twin of :func:`find_candidates`: a grid scan per cluster."""
    grid, dist = view.grid, view.dist
    labels, count = label_frontiers_reference(frontier_cells(view.free, view.known))
    found, unreachable = [], 0
    ox, oy = grid.origin
    res = grid.resolution
    for k in range(count):
        ys, xs = np.nonzero(labels == k)
        if len(ys) * res < min_size:
            continue
        cx, cy = ox + (xs.mean() + 0.5) * res, oy + (ys.mean() + 0.5) * res
        # free 4-neighbours of the frontier cells that the robot can reach
        cand = set()
        for y, x in zip(ys, xs, strict=True):
            for ny, nx in ((y + 1, x), (y - 1, x), (y, x + 1), (y, x - 1)):
                if (
                    0 <= ny < dist.shape[0]
                    and 0 <= nx < dist.shape[1]
                    and np.isfinite(dist[ny, nx])
                ):
                    cand.add((ny, nx))
        if not cand:
            unreachable += 1
            continue
        cells = np.array(sorted(cand))
        d = dist[cells[:, 0], cells[:, 1]]
        gxy = np.stack([ox + (cells[:, 1] + 0.5) * res, oy + (cells[:, 0] + 0.5) * res], 1)
        near = int(np.argmin(np.hypot(gxy[:, 0] - cx, gxy[:, 1] - cy)))
        if _blacklisted(gxy[near, 0], gxy[near, 1], blacklist):
            continue
        goal = (int(cells[near][0]), int(cells[near][1]))
        found.append(Frontier(len(ys), (cx, cy), goal, float(d.min()) * res, math.nan))
    return found, unreachable


@dataclass
class PlanningMap:
    """One replan's view of the map, what :meth:`FrontierPlanner.costs` ranks on."""

    grid: OccupancyGrid
    known: np.ndarray  # bool, seen cells
    free: np.ndarray  # bool
    walls: np.ndarray  # bool
    cost: np.ndarray  # price of entering a cell per cell length (inf: forbidden)
    dist: np.ndarray  # Dijkstra from the robot over ``cost``, cells
    robot: tuple[int, int]  # the robot's cell (iy, ix)

    @property
    def resolution(self) -> float:
        return self.grid.resolution

    def cell_xy(self, cell: tuple[int, int]) -> tuple[float, float]:
        """The centre of cell (iy, ix), metres."""
        res, (ox, oy) = self.grid.resolution, self.grid.origin
        return ox + (cell[1] + 0.5) * res, oy + (cell[0] + 0.5) * res


class FrontierPlanner:
    """A policy: observation in, action out; the map comes from ``map_fn``.

    Subclasses set ``Config`` (a :class:`PlannerConfig` subclass) and implement
    :meth:`costs`; everything else is shared."""

    Config: type[PlannerConfig] = PlannerConfig

    def __init__(self, map_fn, cfg: PlannerConfig | None = None, beams: int = 80) -> None:
        self.map_fn, self.cfg, self.beams = map_fn, cfg or self.Config(), beams
        self.follower = PathFollower(self.cfg.lookahead, self.cfg.v_max, self.cfg.w_max)
        self.reset()

    def reset(self) -> None:
        self.finished = False
        self.unreachable = 0  # frontiers found on the last plan that no path reaches
        self.stuck_for = 0  # actions in a row with frontiers but none reachable
        self.blacklist: list[tuple[float, float]] = []
        self.goal_xy: tuple[float, float] | None = None
        self.best_distance = math.inf
        self.since_progress = 0
        self.steps = 0
        self.replans = 0
        self.last_frontiers: list[Frontier] = []

    def costs(self, frontiers: list[Frontier], view: PlanningMap, pose: np.ndarray) -> list[float]:
        """The planner's rule: one score per candidate, lowest wins (inf: never)."""
        raise NotImplementedError

    # -- planning --------------------------------------------------------------

    def planning_map(self, grid: OccupancyGrid, pose: np.ndarray) -> PlanningMap:
        """The thresholded map, the inflated cost grid and the distance field
        from the robot's cell."""
        c = self.cfg
        visits = grid.visits
        known = visits > 0
        occ = np.where(known, grid.hits / np.maximum(visits, 1), 0.0)
        free = known & (occ <= c.free_threshold)
        walls = known & (occ > grid.occupied_threshold)
        res = grid.resolution
        clearance = wall_distance(walls.astype(np.uint8), res, int(math.ceil(1.0 / res)))
        cost = navigation_cost(clearance, c.robot_radius + c.inflation, 0.5)
        cost[~free] = np.inf
        ix = min(max(int(math.floor((pose[0] - grid.origin[0]) / res)), 0), known.shape[1] - 1)
        iy = min(max(int(math.floor((pose[1] - grid.origin[1]) / res)), 0), known.shape[0] - 1)
        self._open_escape(cost, free, clearance, iy, ix, res)
        dist = cost_to_go(cost, iy, ix)
        return PlanningMap(grid, known, free, walls, cost, dist, (iy, ix))

    def candidates(self, view: PlanningMap) -> list[Frontier]:
        """Frontier clusters large enough, reachable and not blacklisted, in
        label order, their cost not set yet (``unreachable`` counts the rest)."""
        found, self.unreachable = find_candidates(view, self.cfg.min_frontier_size, self.blacklist)
        return found

    def frontiers(self, grid: OccupancyGrid, pose: np.ndarray) -> tuple[list[Frontier], np.ndarray]:
        """Frontiers reachable from ``pose``, best first by :meth:`costs`, and
        the distance field (cells from the robot) they were costed on."""
        view = self.planning_map(grid, pose)
        found = self.candidates(view)
        if found:
            for f, cost in zip(found, self.costs(found, view, pose), strict=True):
                f.cost = float(cost)
            found.sort(key=lambda f: f.cost)  # stable: ties keep label order
        return found, view.dist

    def _open_escape(self, cost, free, clearance, iy, ix, res) -> None:
        """Let the robot leave the inflated band it stands in: free cells
        within ``inflation`` + one cell of it that keep ``robot_radius`` from
        walls cost :data:`ESCAPE_COST` instead of being forbidden."""
        c = self.cfg
        r = int(math.ceil(c.inflation / res)) + 1
        y0, y1 = max(iy - r, 0), min(iy + r + 1, cost.shape[0])
        x0, x1 = max(ix - r, 0), min(ix + r + 1, cost.shape[1])
        yy, xx = np.ogrid[y0 - iy : y1 - iy, x0 - ix : x1 - ix]
        window = cost[y0:y1, x0:x1]  # a view: written in place
        escape = (
            (yy * yy + xx * xx <= r * r)
            & np.isinf(window)
            & free[y0:y1, x0:x1]
            & (clearance[y0:y1, x0:x1] > c.robot_radius)
        )
        window[escape] = ESCAPE_COST
        if free[iy, ix]:  # the robot's own cell, however close to a wall
            cost[iy, ix] = min(cost[iy, ix], ESCAPE_COST)

    def _replan(self, pose: np.ndarray) -> None:
        grid = self.map_fn()
        self.replans += 1
        found, dist = self.frontiers(grid, pose)
        self.last_frontiers = found
        if not found:
            self.follower.set_path(np.zeros((0, 2)))
            self.goal_xy = None
            self.stuck_for += 1
            self.finished = self.unreachable == 0 or self.stuck_for > self.cfg.patience
            return
        self.stuck_for = 0
        best = found[0]
        cells = extract_path(dist, best.goal)[::-1]  # robot -> goal
        ox, oy = grid.origin
        res = grid.resolution
        path = np.array([(ox + (x + 0.5) * res, oy + (y + 0.5) * res) for y, x in cells])
        goal_xy = (float(path[-1, 0]), float(path[-1, 1]))
        if (
            self.goal_xy is None
            or math.hypot(goal_xy[0] - self.goal_xy[0], goal_xy[1] - self.goal_xy[1]) > 0.5
        ):
            self.best_distance, self.since_progress = math.inf, 0  # a new goal
        self.goal_xy = goal_xy
        self.follower.set_path(path)
        steps = np.hypot(*np.diff(path, axis=0).T) if len(path) > 1 else np.zeros(0)
        self._path_left = np.concatenate([np.cumsum(steps[::-1])[::-1], [0.0]])

    def _distance_to_goal(self, pose: np.ndarray) -> float:
        """How far the goal is, as ``progress`` measures it."""
        if self.cfg.progress == "straight" or len(self.follower.path) == 0:
            return math.hypot(self.goal_xy[0] - pose[0], self.goal_xy[1] - pose[1])
        path = self.follower.path
        i = int(np.argmin(np.hypot(*(path - pose[:2]).T)))
        return float(np.hypot(*(path[i] - pose[:2])) + self._path_left[i])

    # -- the policy ---------------------------------------------------------------

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        pose = np.asarray(obs[self.beams : self.beams + 3], dtype=np.float64)
        self.steps += 1
        if self.goal_xy is not None:
            d = self._distance_to_goal(pose)
            if d < self.best_distance - 0.05:
                self.best_distance, self.since_progress = d, 0
            else:
                self.since_progress += 1
            if self.since_progress > self.cfg.patience:
                self.blacklist.append(self.goal_xy)
                self.goal_xy, self.since_progress = None, 0
                self.follower.set_path(np.zeros((0, 2)))
        if (
            (self.steps - 1) % self.cfg.replan_every == 0  # the first action, then every n
            or self.follower.done(pose)
            or self.goal_xy is None
        ):
            self._replan(pose)
        if self.finished:
            return np.zeros(2, np.float32)
        if self.goal_xy is None:  # frontiers, none reachable from here yet
            return TURN_IN_PLACE.copy()
        return self.follower(pose)
