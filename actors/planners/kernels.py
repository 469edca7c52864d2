"""The planners' numba kernels, each a small pure function over arrays with a
plain-Python twin (``*_reference``) that the tests hold it to."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from curiosity_mapper.common.planning import cost_span, cost_to_go_reference, finite_box, settle


@nb.njit(cache=True, nogil=True)
def visible_unknown(known, walls, y, x, rays, max_cells):
    """Unknown cells a scan from the centre of cell (``y``, ``x``) would see:
    ``rays`` rays over 360 deg, stepped half a cell at a time, each stopped by
    a wall cell, the grid's edge or ``max_cells``; unknown cells do not stop
    a ray (the optimistic guess). Each cell counts once."""
    h, w = known.shape
    seen = np.zeros((h, w), dtype=np.bool_)
    count = 0
    steps = int(2 * max_cells)
    for k in range(rays):
        a = 2.0 * math.pi * k / rays
        dx, dy = 0.5 * math.cos(a), 0.5 * math.sin(a)
        fx, fy = x + 0.5, y + 0.5
        for _ in range(steps):
            fx += dx
            fy += dy
            cx, cy = int(math.floor(fx)), int(math.floor(fy))
            if cx < 0 or cy < 0 or cx >= w or cy >= h or walls[cy, cx]:
                break
            if not known[cy, cx] and not seen[cy, cx]:
                seen[cy, cx] = True
                count += 1
    return count


def visible_unknown_reference(known, walls, y, x, rays, max_cells) -> int:
    """Plain twin of :func:`visible_unknown`."""
    h, w = known.shape
    seen: set[tuple[int, int]] = set()
    for k in range(rays):
        a = 2.0 * math.pi * k / rays
        dx, dy = 0.5 * math.cos(a), 0.5 * math.sin(a)
        fx, fy = x + 0.5, y + 0.5
        for _ in range(int(2 * max_cells)):
            fx, fy = fx + dx, fy + dy
            cx, cy = math.floor(fx), math.floor(fy)
            if not (0 <= cx < w and 0 <= cy < h) or walls[cy, cx]:
                break
            if not known[cy, cx]:
                seen.add((cy, cx))
    return len(seen)


@nb.njit(cache=True, nogil=True)
def mean_distance(cost, sy, sx, targets):
    """Mean Dijkstra distance (cells, 8-neighbours, ``cost`` the price of
    entering a cell per cell length) from (``sy``, ``sx``) to the ``targets``
    cells it reaches, and how many it reaches; the search (:func:`~curiosity_
    mapper.common.planning.settle`, on the finite cells' box) stops once every
    target is settled, so a target set near the source costs little. The
    distances are summed nearest first, ties by (y, x): a heap's order."""
    y0, y1, x0, x1 = finite_box(cost)
    if not (y0 <= sy < y1 and x0 <= sx < x1):
        return 0.0, 0
    counts = np.zeros((y1 - y0, x1 - x0), np.int64)
    left = 0
    for y in range(y0, y1):
        for x in range(x0, x1):
            if targets[y, x] and np.isfinite(cost[y, x]):  # a forbidden one is never reached
                counts[y - y0, x - x0] = 1
                left += 1
    if left == 0:
        return 0.0, 0
    dist = np.full(counts.shape, np.inf)
    links = np.empty((3, dist.size), np.int32)
    sub = cost[y0:y1, x0:x1]
    lo, hi = cost_span(sub)
    settle(sub, sy - y0, sx - x0, dist, counts, left, links, lo, hi)
    found = np.empty(left)
    reached = 0
    for y in range(y1 - y0):  # row-major, so that a stable sort breaks ties by (y, x)
        for x in range(x1 - x0):
            if counts[y, x] and np.isfinite(dist[y, x]):
                found[reached] = dist[y, x]
                reached += 1
    found = found[:reached]
    total = 0.0
    for i in np.argsort(found, kind="mergesort"):
        total += found[i]
    return (total / reached if reached else 0.0), reached


def mean_distance_reference(cost, sy, sx, targets) -> tuple[float, int]:
    """Plain twin of :func:`mean_distance`: the heap's whole field, then the
    mean of the targets it reaches, nearest first, ties by (y, x)."""
    field = cost_to_go_reference(cost, sy, sx)
    cells = zip(*np.nonzero(targets), strict=True)
    values = sorted((field[c], c) for c in cells if math.isfinite(field[c]))
    total = 0.0
    for d, _ in values:  # nearest first, ties by (y, x), as the kernel sums them
        total += d
    return (total / len(values) if values else 0.0), len(values)


@nb.njit(cache=True, nogil=True)
def cluster_goals(labels, count, dist, ox, oy, res):
    """Every frontier cluster in two passes over the grid (the plain twin,
    :func:`~.base.find_candidates_reference`, scans the grid once per cluster:
    45 of a replan's 54 ms on flat:1003, ~230 clusters per replan, most of them
    specks below the size limit).

    Per cluster k of ``labels`` (0..count-1): cells, sum of x, sum of y
    (int64), and among the cells' 4-neighbours with a finite ``dist`` the one
    nearest the centroid (ties: the smallest (y, x)) as ``goal`` (iy, ix; -1:
    none) with the smallest ``dist`` of them all as ``near`` (inf: none).
    Distances are the twin's floats (metres from the grid's origin ``ox``,
    ``oy`` and ``res``; an integer sum over a count is the numpy mean exactly),
    so that a tie is broken the same way."""
    h, w = labels.shape
    cells = np.zeros(count, np.int64)
    sx = np.zeros(count, np.int64)
    sy = np.zeros(count, np.int64)
    for y in range(h):
        for x in range(w):
            k = labels[y, x]
            if k >= 0:
                cells[k] += 1
                sx[k] += x
                sy[k] += y
    goal = np.full((count, 2), -1, np.int64)
    best = np.full(count, np.inf)
    near = np.full(count, np.inf)
    cx = ox + (sx / np.maximum(cells, 1) + 0.5) * res
    cy = oy + (sy / np.maximum(cells, 1) + 0.5) * res
    for y in range(h):
        for x in range(w):
            k = labels[y, x]
            if k < 0:
                continue
            for j in range(4):
                ny = y + (1 if j == 0 else -1 if j == 1 else 0)
                nx = x + (1 if j == 2 else -1 if j == 3 else 0)
                if ny < 0 or nx < 0 or ny >= h or nx >= w or not np.isfinite(dist[ny, nx]):
                    continue
                near[k] = min(near[k], dist[ny, nx])
                d = math.hypot(ox + (nx + 0.5) * res - cx[k], oy + (ny + 0.5) * res - cy[k])
                gy, gx = goal[k, 0], goal[k, 1]
                if d < best[k] or (d == best[k] and (ny < gy or (ny == gy and nx < gx))):
                    best[k] = d
                    goal[k, 0], goal[k, 1] = ny, nx
    return cells, sx, sy, goal, near
