"""The explorer's planning map: the planners' (:meth:`~curiosity_mapper.
actors.planners.base.FrontierPlanner.planning_map`), computed only where it
can differ from "unknown".

A robot's grid is sized for the whole world; early in a run and on large
maps most of it is unknown. Thresholds, the wall distance, the navigation
cost and Dijkstra are computed on the known cells' bounding box grown by
:func:`crop_margin` (the wall distance's cap plus two cells), then set into
full-size arrays. Outside that box no cell is free, so nothing there is
reachable; inside it every wall within the cap of a free cell is kept, so
the clearance, the costs and the distance field are exactly the full
grid's (``tests/test_explorer_planning.py`` checks it cell for cell).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from curiosity_mapper.actors.planners.base import PlanningMap
from curiosity_mapper.common.occupancy import CellViews
from curiosity_mapper.common.planning import (
    cost_span,
    cost_to_go,
    cost_to_go_reference,
    finite_box,
    navigation_cost,
    settle,
    wall_distance,
)

CLEARANCE_CAP_M = 1.0  # the planners' wall-distance cap
MERGES = (1, 2)  # the planning grid's cells, in SLAM cells each side (region.CROPS: one each)


@nb.njit(cache=True, nogil=True)
def classify_cells(counts, free_threshold, occupied_threshold):
    """Known, free and wall cells of a count grid (``counts[..., 0]`` hits,
    ``[..., 1]`` visits) and the known cells' bounding box ``(y0, y1, x0, x1)``,
    ends exclusive (all zero when nothing is known)."""
    h, w = counts.shape[0], counts.shape[1]
    known = np.zeros((h, w), np.bool_)
    free = np.zeros((h, w), np.bool_)
    walls = np.zeros((h, w), np.bool_)
    y0, y1, x0, x1 = h, 0, w, 0
    for y in range(h):
        for x in range(w):
            v = counts[y, x, 1]
            if v <= 0:
                continue
            occ = counts[y, x, 0] / v
            known[y, x] = True
            free[y, x] = occ <= free_threshold
            walls[y, x] = occ > occupied_threshold
            y0, y1 = min(y0, y), max(y1, y + 1)
            x0, x1 = min(x0, x), max(x1, x + 1)
    if y1 == 0:
        y0, x0 = 0, 0
    return known, free, walls, np.array([y0, y1, x0, x1])


def classify_cells_reference(counts, free_threshold, occupied_threshold):
    """Plain twin of :func:`classify_cells` (the planners' numpy expressions)."""
    hits, visits = counts[..., 0], counts[..., 1]
    known = visits > 0
    occ = np.where(known, hits / np.maximum(visits, 1), 0.0)
    free = known & (occ <= free_threshold)
    walls = known & (occ > occupied_threshold)
    ys, xs = np.nonzero(known)
    box = [ys.min(), ys.max() + 1, xs.min(), xs.max() + 1] if len(ys) else [0, 0, 0, 0]
    return known, free, walls, np.array(box)


def crop_margin(resolution: float) -> int:
    """Cells around the known box that keep the clearance exact."""
    return int(math.ceil(CLEARANCE_CAP_M / resolution)) + 2


def cropped_planning_map(planner, grid, pose: np.ndarray) -> PlanningMap:
    """``planner``'s planning map of ``grid`` at ``pose`` (its thresholds,
    inflation and escape rule), computed on the known box only."""
    c, res = planner.cfg, grid.resolution
    known, free, walls, box = classify_cells(grid.counts, c.free_threshold, grid.occupied_threshold)
    h, w = known.shape
    ix = min(max(int(math.floor((pose[0] - grid.origin[0]) / res)), 0), w - 1)
    iy = min(max(int(math.floor((pose[1] - grid.origin[1]) / res)), 0), h - 1)
    m = crop_margin(res)
    y0, x0 = max(min(int(box[0]), iy) - m, 0), max(min(int(box[2]), ix) - m, 0)
    y1, x1 = min(max(int(box[1]), iy + 1) + m, h), min(max(int(box[3]), ix + 1) + m, w)
    sub_free = free[y0:y1, x0:x1]
    clearance = wall_distance(walls[y0:y1, x0:x1].astype(np.uint8), res, int(math.ceil(1.0 / res)))
    bias = getattr(grid, "clearance_bias", 0.0)  # a merged grid's (MergedGrid)
    if bias:
        clearance[clearance > 0] += bias  # a wall cell stays a wall
    sub_cost = navigation_cost(clearance, c.robot_radius + c.inflation, 0.5)
    sub_cost[~sub_free] = np.inf
    planner._open_escape(sub_cost, sub_free, clearance, iy - y0, ix - x0, res)
    sub_dist = cost_to_go(sub_cost, iy - y0, ix - x0)
    cost = np.full((h, w), np.inf)
    dist = np.full((h, w), np.inf)
    cost[y0:y1, x0:x1] = sub_cost
    dist[y0:y1, x0:x1] = sub_dist
    return PlanningMap(grid, known, free, walls, cost, dist, (iy, ix))


# -- a coarser planning grid: the SLAM grid's cells merged f x f -------------------


@nb.njit(cache=True, nogil=True)
def merge_counts(counts, f, free_threshold, occupied_threshold):
    """A count grid of ``f`` x ``f`` blocks of ``counts`` (``[..., 0]`` hits,
    ``[..., 1]`` visits) that classifies as the blocks do: a wall where any
    cell is a wall (hits 1 of 1 visit), else free where at least half the
    cells are free (0 of 1), seen but neither where at least half are seen
    (1 of 2), unknown otherwise (0 of 0). A block past the grid's edge has
    only its cells inside.

    Walls are kept whole. Half, not all: the gaps an 80-beam scan leaves
    between its beams are single cells, and a block made unknown by one of
    them joins the pocket behind a small frontier to the unseen rooms (with
    "all", told the truth the explorer drove 0.98 x info-gain's path on
    validation flats; with "half" 0.86 x, against 0.89 x at 5 cm)."""
    h, w = counts.shape[0], counts.shape[1]
    hb, wb = (h + f - 1) // f, (w + f - 1) // f
    # One pass over the cells in memory order, tallying each block's seen,
    # wall and free cells (block by block, it walked f rows at a time: 1.6 x
    # slower on a house-sized grid); then the blocks' classes.
    seen = np.zeros((hb, wb), np.int32)
    walls = np.zeros((hb, wb), np.int32)
    free = np.zeros((hb, wb), np.int32)
    for y in range(h):
        by = y // f
        for x in range(w):
            v = counts[y, x, 1]
            if v <= 0:
                continue
            bx = x // f
            seen[by, bx] += 1
            occ = counts[y, x, 0] / v
            if occ > occupied_threshold:
                walls[by, bx] += 1
            elif occ <= free_threshold:
                free[by, bx] += 1
    out = np.zeros((hb, wb, 2), np.int32)
    for by in range(hb):
        rows = min(by * f + f, h) - by * f
        for bx in range(wb):
            if seen[by, bx] == 0:
                continue
            half = (rows * (min(bx * f + f, w) - bx * f) + 1) // 2
            if walls[by, bx] > 0:
                out[by, bx, 0], out[by, bx, 1] = 1, 1
            elif free[by, bx] >= half:
                out[by, bx, 1] = 1
            elif seen[by, bx] >= half:
                out[by, bx, 0], out[by, bx, 1] = 1, 2
    return out


def merge_counts_reference(counts, f, free_threshold, occupied_threshold):
    """Plain twin of :func:`merge_counts`: the blocks' classes by numpy."""
    h, w = counts.shape[:2]
    hb, wb = -(-h // f), -(-w // f)
    visits = counts[..., 1]
    occ = np.where(visits > 0, counts[..., 0] / np.maximum(visits, 1), 0.0)
    out = np.zeros((hb, wb, 2), np.int32)
    for by in range(hb):
        for bx in range(wb):
            block = (slice(by * f, by * f + f), slice(bx * f, bx * f + f))
            seen, o = visits[block] > 0, occ[block]
            half = (seen.size + 1) // 2
            if (seen & (o > occupied_threshold)).any():
                out[by, bx] = (1, 1)
            elif (seen & (o <= free_threshold)).sum() >= half:
                out[by, bx] = (0, 1)
            elif seen.sum() >= half:
                out[by, bx] = (1, 2)
    return out


class MergedGrid(CellViews):
    """The planner's view of a SLAM grid at ``f`` times its cell size
    (:func:`merge_counts`): the same origin, ``resolution`` x ``f``. Cells
    ``(y, x)`` here cover the SLAM grid's ``f y .. f y + f - 1``.

    A wall block's centre lies up to half a block from the wall cell in it,
    so the clearance measured between block centres runs short:
    ``clearance_bias`` (one SLAM cell a merged cell adds, each side) is
    added back to it. Without it doors the 5 cm map lets the robot through
    were shut (told the truth, 2 of 50 validation runs stopped short of 95 %
    with every frontier left unreachable)."""

    def __init__(self, grid, f: int, free_threshold: float) -> None:
        if not free_threshold < 0.5 <= grid.occupied_threshold:
            raise ValueError(  # the merged counts' "seen, neither" reads 0.5
                f"merging needs free_threshold < 0.5 <= occupied_threshold, got "
                f"{free_threshold} and {grid.occupied_threshold}"
            )
        self.source = grid
        self.factor = int(f)
        self.clearance_bias = (self.factor - 1) * grid.resolution
        self.resolution = grid.resolution * f
        self.origin = grid.origin
        self.occupied_threshold = grid.occupied_threshold
        self.counts = merge_counts(
            grid.counts, self.factor, free_threshold, self.occupied_threshold
        )


def merged_map(map_fn, f: int, free_threshold: float):
    """``map_fn`` with each grid it returns merged ``f`` x ``f`` (``f`` 1: itself)."""
    if f == 1:
        return map_fn
    return lambda: MergedGrid(map_fn(), f, free_threshold)


# -- the explorer's tour over open candidates (RegionRule with tour > 0) ---------


@nb.njit(cache=True, nogil=True)
def pair_cells(cost, ys, xs):
    """``(n, n)``: :func:`~curiosity_mapper.common.planning.cost_to_go`'s
    path length in cells from cell ``(ys[i], xs[i])`` to cell ``(ys[j],
    xs[j])``; inf where unreachable. Each search (:func:`~curiosity_mapper.
    common.planning.settle`, on the finite cells' bounding box) stops once
    all ``n`` cells are settled: on a map the size of a flat this is several
    times faster than ``n`` whole cost-to-go fields."""
    n = ys.shape[0]
    out = np.full((n, n), np.inf)
    y0, y1, x0, x1 = finite_box(cost)
    sub = cost[y0:y1, x0:x1]
    lo, hi = cost_span(sub)  # once for the n searches
    targets = np.zeros((y1 - y0, x1 - x0), np.int64)
    inside = np.zeros(n, np.bool_)
    for b in range(n):
        inside[b] = y0 <= ys[b] < y1 and x0 <= xs[b] < x1 and np.isfinite(cost[ys[b], xs[b]])
        if inside[b]:  # a forbidden cell is never settled: not waited for
            targets[ys[b] - y0, xs[b] - x0] += 1
    wanted = int(inside.sum())
    dist = np.empty((y1 - y0, x1 - x0))
    links = np.empty((3, dist.size), np.int32)
    for a in range(n):
        if not inside[a]:
            continue
        dist[:, :] = np.inf
        settle(sub, ys[a] - y0, xs[a] - x0, dist, targets, wanted, links, lo, hi)
        for b in range(n):
            if inside[b]:
                out[a, b] = dist[ys[b] - y0, xs[b] - x0]
    return out


def pair_cells_reference(cost: np.ndarray, ys, xs) -> np.ndarray:
    """Plain twin of :func:`pair_cells`: one whole field per cell, by the heap's twin."""
    out = np.full((len(ys), len(ys)), np.inf)
    for a in range(len(ys)):
        field = cost_to_go_reference(cost, int(ys[a]), int(xs[a]))
        out[a] = [field[y, x] for y, x in zip(ys, xs, strict=True)]
    return out


@nb.njit(cache=True, nogil=True)
def shortest_open_tour(metres):
    """The order of nodes 1..n-1 on the shortest path from node 0 through
    all of them, ending anywhere (Held and Karp's dynamic programme over
    subsets, exact; ``metres[i, j]`` from i to j). The first of equally short
    tours in the order of the nodes' indices."""
    n = metres.shape[0]
    m = n - 1
    order = np.empty(max(m, 0), np.int64)
    if m <= 0:
        return order
    full = (1 << m) - 1
    best = np.full((1 << m, m), np.inf)
    back = np.full((1 << m, m), -1, np.int64)
    for j in range(m):
        best[1 << j, j] = metres[0, j + 1]
    for mask in range(1, full + 1):
        for j in range(m):
            d = best[mask, j]
            if d == np.inf or not (mask >> j) & 1:
                continue
            for k in range(m):
                if (mask >> k) & 1:
                    continue
                nd = d + metres[j + 1, k + 1]
                nxt = mask | (1 << k)
                if nd < best[nxt, k]:
                    best[nxt, k] = nd
                    back[nxt, k] = j
    last = 0
    for j in range(1, m):
        if best[full, j] < best[full, last]:
            last = j
    mask = full
    for pos in range(m - 1, -1, -1):
        order[pos] = last + 1
        prev = back[mask, last]
        mask ^= 1 << last
        last = prev
    return order


def shortest_open_tour_reference(metres: np.ndarray) -> list[int]:
    """Plain twin of :func:`shortest_open_tour`: every order, the shortest."""
    import itertools

    n = len(metres)
    best, order = np.inf, []
    for perm in itertools.permutations(range(1, n)):
        length = sum(metres[a, b] for a, b in zip((0, *perm), perm, strict=False))
        if length < best:
            best, order = length, list(perm)
    return order
