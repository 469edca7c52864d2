"""How short an exploration can be: an oracle reference tour and a lower bound.

Both are computed on the TRUE map of a world, for one start, against the
footprint the env's completeness counts (free cells 4-connected to the start
plus the non-free cells 8-touching them, :meth:`World.footprint`), with the
same sensor model:

- **seen**: a footprint cell is seen from a cell when the straight segment
  from that cell's centre to the footprint cell's centre is at most the LiDAR
  range long (``LidarConfig``'s ``max_range``, 10 m) and enters no wall cell
  before it; for a wall cell, a segment to a point 0.45 cell from the centre
  towards one of its corners will also do, so that a wall met at a grazing
  angle counts, as the LiDAR's ray that enters it through its face makes it
  known (:func:`curiosity_mapper.common.sight.sees`, exact integer geometry).
  This is a LiDAR with a ray to every cell, seeing from cell centres (the
  robot's 80 beams see fewer cells from a standstill, but it scans as it
  drives).

:func:`oracle_tour` -- a **reference**, an upper estimate of the shortest path
that sees ``coverage`` (95 %) of the footprint, not an optimum:

1. viewpoints: the cells of a square lattice (``spacing`` metres) where the
   robot's disk (``RobotConfig.radius``, 0.15 m), centred on the cell, touches
   no wall (the simulator's own collision test) and which the robot can reach
   from the start through such cells; the start itself sees for free;
2. greedy covers: viewpoints are added, the one that sees the most cells not
   yet seen first (ties: the lowest lattice index), until ``coverage`` is seen
   or nothing is gained; then, last added first, every viewpoint whose removal
   keeps the coverage is dropped. Beside this cover, two more rank by new
   cells per (path metres to the nearest stop so far + 0.5 m, resp. 2 m);
3. each cover is joined by an open tour from the start with OR-Tools' routing
   solver (guided local search stopped after a fixed number of solutions, so
   the result does not depend on the machine's speed; a dummy end node at
   zero cost from everywhere leaves the tour open), over 8-neighbour Dijkstra
   path lengths through the collision-free cells. Then, up to 5 rounds: in
   tour order each viewpoint moves to the lattice cell that keeps the coverage
   and makes the legs to its tour neighbours shortest, redundant ones are
   dropped, and the tour is solved again. The shortest of the three tours is
   returned. ``length_m`` sums its path lengths: a path the robot could drive,
   so a feasible way to see ``coverage``, but no optimum.

:func:`lower_bound` -- no path that sees ``coverage`` of the footprint (under
the sensor model above) is shorter. For each footprint cell take the path
distance from the start to the nearest cell that sees it; any such path must
reach, for ``coverage`` of the cells, a cell that sees them, so it is at least
the ``coverage`` order statistic of those distances (the ``ceil(coverage * N)``
-th smallest, not an interpolated quantile). Computed as a sweep: all cells
the robot may stand in, in order of path distance, until ``coverage`` of the
footprint has been seen. What was approximated, each on the side of a lower
figure:

- where the robot may stand: every cell that contains ANY point at least the
  radius from every wall square, i.e. whose centre is at least
  ``radius - (sqrt(2) - 1) * resolution / 2`` from every wall-cell centre (a
  superset of the robot's true free space, reached from the start through
  8-neighbours);
- path length: the 8-neighbour Dijkstra length divided by
  ``1 / cos(pi / 8)`` (1.082), the most an 8-neighbour path exceeds the
  straight line it follows;
- not accounted for: the robot stands and sees from continuous positions,
  the bound from cell centres (a cell's rounding: under 4 cm per turn of the
  path), and a real ray makes a free cell known wherever it crosses it, the
  model only through its centre (a wall cell: through its centre or corner
  points).

Both are deterministic and cached in memory by (world digest, start x, y,
parameters); the ``seconds`` returned is the time the first computation took.
"""

from __future__ import annotations

import hashlib
import math
import time

import numpy as np

from curiosity_mapper.common.planning import cost_to_go, wall_distance
from curiosity_mapper.common.robot import LidarConfig, RobotConfig, disk_collides
from curiosity_mapper.common.sight import first_sight_sweep, sight_matrix
from curiosity_mapper.common.world import FREE, World, WorldError, dilate8, flood_fill

LIDAR_RANGE = LidarConfig().max_range
ROBOT_RADIUS = RobotConfig().radius
OCTILE_EXCESS = 1.0 / math.cos(math.pi / 8.0)  # the most an 8-neighbour path exceeds a line
TOUR_SOLUTIONS = 200  # guided local search stops after this many solutions (deterministic)
GAIN_PER_METRE_DETOURS = (0.5, 2.0)  # the other greedy covers tried; the shortest tour kept
SWAP_PASSES = 5  # rounds of moving viewpoints along the tour, each re-solved
SWEEP_BAND = 512  # viewpoints the lower bound visits in space order at a time (speed only)
_CACHE: dict[tuple, dict] = {}


def world_digest(world: World) -> str:
    """A digest of what the figures depend on: the cells, resolution and origin."""
    h = hashlib.sha256(np.ascontiguousarray(world.cells).tobytes())
    h.update(repr((world.cells.shape, world.resolution, world.origin)).encode())
    return h.hexdigest()[:16]


def oracle_tour(world: World, start_pose, coverage: float = 0.95, spacing: float = 0.25) -> dict:
    """The greedy-viewpoint open tour on the true map (a reference, not an optimum).

    Returns ``length_m`` (metres), ``viewpoints`` (how many the tour visits,
    the start not counted), ``coverage`` (the share of the footprint seen),
    ``waypoints`` ([x, y] of the start and the viewpoints in tour order) and
    ``seconds``."""
    key = ("tour", world_digest(world), *_xy(start_pose), float(coverage), float(spacing))
    if key not in _CACHE:
        _CACHE[key] = _oracle_tour(world, start_pose, coverage, spacing)
    return dict(_CACHE[key])


def lower_bound(world: World, start_pose, coverage: float = 0.95) -> dict:
    """The ``coverage`` quantile of the path distance to the nearest cell that
    sees each footprint cell (a lower bound on any path that sees ``coverage``).

    Returns ``length_m`` (metres; inf when no reachable cell sees that much)
    and ``seconds``."""
    key = ("bound", world_digest(world), *_xy(start_pose), float(coverage))
    if key not in _CACHE:
        _CACHE[key] = _lower_bound(world, start_pose, coverage)
    return dict(_CACHE[key])


def _xy(start_pose) -> tuple[float, float]:
    pose = np.asarray(start_pose, dtype=np.float64).ravel()
    return float(pose[0]), float(pose[1])


def _start_cell(world: World, start_pose) -> tuple[int, int]:
    """(iy, ix) of the start, which must lie in a free cell."""
    x, y = _xy(start_pose)
    ix, iy = world.cell_of(x, y)
    if not world.inside(ix, iy) or world.cells[iy, ix] != FREE:
        raise WorldError(f"{world.name}: start ({x:.2f}, {y:.2f}) is not in a free cell")
    return iy, ix


def _footprint(world: World, start: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(iy, ix) of the footprint cells, as :meth:`World.footprint` defines it."""
    free = world.cells == FREE
    reach = flood_fill(free, (start[1], start[0]))
    ty, tx = np.nonzero(reach | (dilate8(reach) & ~free))
    return ty.astype(np.int64), tx.astype(np.int64)


def _path_metres(world: World, allowed: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """8-neighbour Dijkstra metres from ``start`` through ``allowed`` cells
    (the start cell allowed whatever its clearance; inf where unreachable)."""
    cost = np.where(allowed, 1.0, np.inf)
    cost[start] = 1.0
    return cost_to_go(cost, start[0], start[1]) * world.resolution


def _collision_free(world: World) -> np.ndarray:
    """Cells where the robot's disk, centred on the cell, touches no wall."""
    ox, oy = world.origin
    res = world.resolution
    ok = np.zeros(world.shape, dtype=bool)
    # A centre nearer a wall-cell centre than the radius collides: no test needed.
    near = wall_distance(world.solid, res, 8) >= ROBOT_RADIUS
    for iy, ix in zip(*np.nonzero(near), strict=True):
        ok[iy, ix] = not disk_collides(
            world.solid, ox, oy, res, ox + (ix + 0.5) * res, oy + (iy + 0.5) * res, ROBOT_RADIUS
        )
    return ok


def _range_cells(world: World) -> float:
    return LIDAR_RANGE / world.resolution


def _lower_bound(world: World, start_pose, coverage: float) -> dict:
    t0 = time.perf_counter()
    start = _start_cell(world, start_pose)
    ty, tx = _footprint(world, start)
    res = world.resolution
    margin = ROBOT_RADIUS - (math.sqrt(2.0) - 1.0) * res / 2.0
    standable = wall_distance(world.solid, res, 8) >= margin - 1e-9
    dist = _path_metres(world, standable, start)
    cells = np.flatnonzero(np.isfinite(dist))
    cells = cells[np.argsort(dist.ravel()[cells], kind="stable")]  # the start first (0 m)
    vy, vx = np.divmod(cells, world.shape[1])
    need = math.ceil(coverage * len(ty))
    j, _ = first_sight_sweep(world.solid, vy, vx, ty, tx, _range_cells(world), need, SWEEP_BAND)
    length = math.inf if j < 0 else float(dist.ravel()[cells[j]]) / OCTILE_EXCESS
    return {"length_m": length, "seconds": time.perf_counter() - t0}


def _oracle_tour(world: World, start_pose, coverage: float, spacing: float) -> dict:
    t0 = time.perf_counter()
    start = _start_cell(world, start_pose)
    ty, tx = _footprint(world, start)
    allowed = _collision_free(world)
    dist = _path_metres(world, allowed, start)
    vy, vx = _lattice(world, np.isfinite(dist) & allowed, spacing)
    reach = _range_cells(world)
    seen = sight_matrix(world.solid, vy, vx, ty, tx, reach).astype(bool)
    sy, sx = np.array([start[0]]), np.array([start[1]])
    from_start = sight_matrix(world.solid, sy, sx, ty, tx, reach)[0].astype(bool)
    need = math.ceil(coverage * len(ty))
    fields = _LatticeMetres(world, allowed, vy, vx, dist)
    tours = []
    for detour in (None, *GAIN_PER_METRE_DETOURS):
        order = _solve(fields, _greedy_cover(seen, from_start, need, fields, detour))
        for _ in range(SWAP_PASSES):
            if not _swap_pass(seen, from_start, need, fields, order):
                break
            chosen = _drop_redundant(seen, from_start, list(dict.fromkeys(order)), need)
            order = _solve(fields, chosen)
        tours.append((fields.length(order), order))
    order = min(tours, key=lambda t: t[0])[1]  # the first of equals
    covered = from_start | seen[order].any(axis=0)
    cells = [start] + [(int(vy[j]), int(vx[j])) for j in order]
    ox, oy = world.origin
    res = world.resolution
    return {
        "length_m": fields.length(order),
        "viewpoints": len(order),
        "coverage": float(covered.mean()),
        "waypoints": [[ox + (c[1] + 0.5) * res, oy + (c[0] + 0.5) * res] for c in cells],
        "seconds": time.perf_counter() - t0,
    }


class _LatticeMetres:
    """Path metres from the start (-1) or a viewpoint to every viewpoint, one
    Dijkstra per viewpoint asked for, kept."""

    def __init__(self, world, allowed, vy, vx, from_start) -> None:
        self.world, self.allowed, self.vy, self.vx = world, allowed, vy, vx
        self._rows = {-1: from_start[vy, vx]}

    def __call__(self, j: int) -> np.ndarray:
        if j not in self._rows:
            cell = (int(self.vy[j]), int(self.vx[j]))
            self._rows[j] = _path_metres(self.world, self.allowed, cell)[self.vy, self.vx]
        return self._rows[j]

    def between(self, a: int, b: int) -> float:
        """One metric whichever way it was measured (the start's cell is
        allowed whatever its clearance, so the two ways may differ there)."""
        if a == -1 or b == -1:
            return float(self(-1)[b if a == -1 else a])
        return float(max(self(a)[b], self(b)[a]))

    def length(self, order: list[int]) -> float:
        """The open tour's metres: the start, then ``order``."""
        stops = [-1, *order]
        return sum(self.between(a, b) for a, b in zip(stops, stops[1:], strict=False))


def _solve(fields: _LatticeMetres, chosen: list[int]) -> list[int]:
    """The chosen viewpoints in the order of OR-Tools' open tour from the start."""
    stops = [-1, *chosen]
    metres = np.array([[fields.between(a, b) for b in stops] for a in stops])
    return [chosen[i - 1] for i in _open_tour(metres)[1:]]


def _swap_pass(seen, from_start, need, fields, order: list[int]) -> bool:
    """In tour order, move each viewpoint to the one that keeps the coverage
    and makes the legs to its tour neighbours shortest; True if any moved."""
    counts = from_start.astype(np.int64) + seen[order].sum(axis=0)
    target = min(need, int((counts > 0).sum()))
    moved = False
    for p, j in enumerate(order):
        base = counts - seen[j]
        missing = target - int((base > 0).sum())
        legs = fields(order[p - 1] if p else -1).copy()
        if p + 1 < len(order):
            legs += fields(order[p + 1])
        legs[seen[:, base == 0].sum(axis=1) < missing] = np.inf
        best = int(np.argmin(legs))  # the first of equals: deterministic
        if legs[best] < legs[j] - 1e-6:
            order[p] = best
            counts = base + seen[best]
            moved = True
    return moved


def _lattice(world: World, ok: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """(iy, ix) of the ``ok`` cells on a square lattice ``spacing`` metres apart."""
    step = max(1, round(spacing / world.resolution))
    mask = np.zeros_like(ok)
    mask[step // 2 :: step, step // 2 :: step] = True
    vy, vx = np.nonzero(ok & mask)
    return vy.astype(np.int64), vx.astype(np.int64)


def _greedy_cover(seen, already, need: int, fields=None, detour=None) -> list[int]:
    """Greedy set cover: viewpoint indices (rows of ``seen``) until ``need``
    targets are covered or nothing is gained; then the redundant ones dropped.
    Each step takes the most new cells or, with ``detour`` (metres), the most
    new cells per (path metres to the nearest stop so far + ``detour``)."""
    covered = already.copy()
    gains = seen[:, ~covered].sum(axis=1)
    chosen: list[int] = []
    nearest = fields(-1).copy() if detour is not None else None
    while covered.sum() < need and len(gains) and gains.max() > 0:
        score = gains if detour is None else gains / (nearest + detour)
        best = int(np.argmax(score))  # the first of equals: deterministic
        if detour is not None:
            nearest = np.minimum(nearest, fields(best))
        new = seen[best] & ~covered
        covered |= new
        gains -= seen[:, new].sum(axis=1)
        chosen.append(best)
    return _drop_redundant(seen, already, chosen, need)


def _drop_redundant(seen, already, chosen: list[int], need: int) -> list[int]:
    """Last first, drop every viewpoint whose removal keeps the coverage."""
    counts = seen[chosen].sum(axis=0) + already
    target = min(need, int((counts > 0).sum()))
    kept = list(chosen)
    for j in reversed(chosen):
        drop = counts - seen[j]
        if int((drop > 0).sum()) >= target:
            counts = drop
            kept.remove(j)
    return kept


def _open_tour(metres: np.ndarray) -> list[int]:
    """Node order of the shortest open tour from node 0 that OR-Tools finds."""
    n = len(metres)
    if n <= 2:
        return list(range(n))
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    dummy = n  # the tour's end: free to reach from anywhere, so the path stays open
    cost = np.zeros((n + 1, n + 1), dtype=np.int64)
    cost[:n, :n] = np.round(metres * 1000.0)  # millimetres
    manager = pywrapcp.RoutingIndexManager(n + 1, 1, [0], [dummy])
    routing = pywrapcp.RoutingModel(manager)

    def arc(i, j):
        return int(cost[manager.IndexToNode(i), manager.IndexToNode(j)])

    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitCallback(arc))
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    params.solution_limit = TOUR_SOLUTIONS
    solution = routing.SolveWithParameters(params)
    order, index = [], routing.Start(0)
    while not routing.IsEnd(index):
        order.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    return order
