"""Grid path planning and path following (scripted routes, frontier baseline).

:func:`wall_distance` is the distance from each cell to the nearest solid one
(numba, an exact distance transform; :func:`wall_distance_reference` is the
plain brute-force twin). :func:`cost_to_go` runs Dijkstra over 8-neighbours from a goal
(:func:`settle`, a bucket queue; :func:`cost_to_go_reference` is the heap
twin); :func:`extract_path` walks down that field. :class:`PathFollower` is pure
pursuit that turns the path into the env's raw actions.
"""

from __future__ import annotations

import heapq
import math

import numba as nb
import numpy as np

SQRT2 = math.sqrt(2.0)


@nb.njit(cache=True, nogil=True)
def _squared_distance_1d(f, out, v, z):
    """Lower envelope of the parabolas (q - p)^2 + f[p] (Felzenszwalb and
    Huttenlocher 2012): ``out[q] = min_p (q - p)^2 + f[p]``, exact, O(n).
    ``v`` and ``z`` are scratch (n and n + 1 long)."""
    n = f.shape[0]
    k = 0
    v[0] = 0
    z[0] = -np.inf
    z[1] = np.inf
    for q in range(1, n):
        s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * (q - v[k]))
        while s <= z[k]:  # stops at k = 0, where z is -inf
            k -= 1
            s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * (q - v[k]))
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = np.inf
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        p = v[k]
        out[q] = (q - p) * (q - p) + f[p]


@nb.njit(cache=True, nogil=True)
def _transform_columns(d2):
    """:func:`_squared_distance_1d` down every column of ``d2``, in place."""
    hp, wp = d2.shape
    f = np.empty(hp)
    col = np.empty(hp)
    v = np.empty(hp, dtype=np.int64)
    z = np.empty(hp + 1)
    for x in range(wp):
        for y in range(hp):
            f[y] = d2[y, x]
        _squared_distance_1d(f, col, v, z)
        for y in range(hp):
            d2[y, x] = col[y]


@nb.njit(cache=True, nogil=True)
def wall_distance(solid, res, max_cells):
    """Metres from each cell centre to the nearest solid cell centre, capped at
    ``max_cells * res`` (0 on solid cells; beyond the border counts as solid).

    An exact Euclidean distance transform, two 1-D passes over a grid padded
    with one solid ring: linear in the cells, whatever the cap (the windowed
    brute force this replaced took 0.12 s a call on a flat's map, which the
    frontier planner paid at every replan)."""
    h, w = solid.shape
    big = float((h + w + 4) ** 2)
    hp, wp = h + 2, w + 2
    d2 = np.empty((hp, wp))
    for y in range(hp):
        for x in range(wp):
            inside = 0 < y < hp - 1 and 0 < x < wp - 1
            d2[y, x] = big if inside and not solid[y - 1, x - 1] else 0.0
    _transform_columns(d2)
    _transform_columns(d2.T)  # the rows: the same pass over the transposed view
    out = np.empty((h, w))
    for y in range(h):
        for x in range(w):
            out[y, x] = min(math.sqrt(d2[y + 1, x + 1]), max_cells) * res
    return out


def wall_distance_reference(solid: np.ndarray, res: float, max_cells: int) -> np.ndarray:
    """Plain twin of :func:`wall_distance` (the border counts as solid)."""
    h, w = solid.shape
    padded = np.ones((h + 2, w + 2), dtype=bool)
    padded[1:-1, 1:-1] = solid.astype(bool)
    ys, xs = np.nonzero(padded)
    ys, xs = ys - 1, xs - 1
    out = np.empty((h, w))
    for y in range(h):
        for x in range(w):
            d = math.sqrt(float(np.min((ys - y) ** 2 + (xs - x) ** 2)))
            out[y, x] = min(d, max_cells) * res
    return out


@nb.njit(cache=True, nogil=True)
def finite_box(cost):
    """The bounding box ``(y0, y1, x0, x1)`` of ``cost``'s finite cells, ends
    exclusive (all zero when none is finite)."""
    h, w = cost.shape
    y0, y1, x0, x1 = h, 0, w, 0
    for y in range(h):
        for x in range(w):
            if np.isfinite(cost[y, x]):
                y0, y1 = min(y0, y), max(y1, y + 1)
                x0, x1 = min(x0, x), max(x1, x + 1)
    if y1 == 0:
        return 0, 0, 0, 0
    return y0, y1, x0, x1


@nb.njit(cache=True, nogil=True)
def cost_span(cost):
    """The cheapest and the dearest finite cost of ``cost`` (``(inf, 0.0)``
    when none is finite), what :func:`settle` sizes its buckets by; a caller
    searching one grid many times finds them once. Raises on a cost <= 0."""
    lo, hi = np.inf, 0.0
    h, w = cost.shape
    for y in range(h):
        for x in range(w):
            c = cost[y, x]
            if np.isfinite(c):
                if c <= 0.0:
                    raise ValueError("cost_to_go: costs must be positive or inf")
                lo, hi = min(lo, c), max(hi, c)
    return lo, hi


@nb.njit(cache=True, nogil=True)
def settle(cost, gy, gx, dist, targets, wanted, links, lo, hi):
    """Dijkstra from cell ``(gy, gx)`` over 8-neighbours into ``dist`` (all
    inf on entry; inf where not reached; it may be a view into a larger
    array); ``cost`` is the price of entering a cell per cell length,
    positive or inf (forbidden), and ``lo``, ``hi`` its :func:`cost_span`.
    With ``wanted`` > 0 it stops once cells whose ``targets`` counts sum to
    ``wanted`` are settled (their distances final; others may be partial);
    ``wanted`` <= 0 settles every reachable cell and ``targets`` is not read.
    ``links`` is scratch, ``(3, cells)`` int32, any content: a caller
    searching one grid many times allocates it once.

    A bucket queue instead of a heap: buckets a little narrower than the
    cheapest step. A cell in bucket k can be lowered only by a cell at least
    one step cheaper, in a bucket before k, so when bucket k comes up every
    distance in it is final and its cells are settled in any order. Each
    distance is the minimum over its neighbours of ``d + cost x step``,
    which has one solution, so the field is a heap's bit for bit. The width
    leaves a margin of 1e-9 of the cheapest step, more than the rounding of
    a distance below about 1e6 cheapest steps (``docs/architecture.md``)."""
    h, w = cost.shape
    if not np.isfinite(cost[gy, gx]):
        return
    width = lo * (1.0 - 1e-9)
    slots = int(math.ceil(hi * SQRT2 / width)) + 2  # the furthest a step can jump, and one
    head = np.full(slots, -1, np.int64)
    nxt, prv, where = links[0], links[1], links[2]  # where: its bucket's slot; -1 never
    for y in range(h):  # queued, -2 settled or forbidden (never entered)
        for x in range(w):
            where[y * w + x] = -1 if np.isfinite(cost[y, x]) else -2
    start = gy * w + gx
    dist[gy, gx] = 0.0
    head[0], nxt[start], prv[start], where[start] = start, -1, -1, 0
    queued, k, left = 1, 0, wanted
    while queued > 0:
        slot = k % slots
        while head[slot] >= 0:
            v = head[slot]
            head[slot] = nxt[v]
            if nxt[v] >= 0:
                prv[nxt[v]] = -1
            where[v] = -2
            queued -= 1
            y, x = v // w, v % w
            if wanted > 0:
                left -= targets[y, x]
                if left <= 0:
                    return
            d = dist[y, x]
            inside = 0 < y < h - 1 and 0 < x < w - 1  # no neighbour off the grid
            for dy in range(-1, 2):
                ny = y + dy
                if not inside and (ny < 0 or ny >= h):
                    continue
                for dx in range(-1, 2):
                    nx = x + dx
                    if (dy == 0 and dx == 0) or (not inside and (nx < 0 or nx >= w)):
                        continue
                    u = ny * w + nx
                    if where[u] == -2:
                        continue
                    nd = d + cost[ny, nx] * (SQRT2 if dx != 0 and dy != 0 else 1.0)
                    if nd >= dist[ny, nx]:
                        continue
                    dist[ny, nx] = nd
                    if where[u] >= 0:  # queued: out of its bucket
                        if prv[u] >= 0:
                            nxt[prv[u]] = nxt[u]
                        else:
                            head[where[u]] = nxt[u]
                        if nxt[u] >= 0:
                            prv[nxt[u]] = prv[u]
                    else:
                        queued += 1
                    b = int(nd / width) % slots
                    where[u], prv[u], nxt[u] = b, -1, head[b]
                    if head[b] >= 0:
                        prv[head[b]] = u
                    head[b] = u
        k += 1


@nb.njit(cache=True, nogil=True)
def cost_to_go(cost, gy, gx):
    """Dijkstra from the goal cell over 8-neighbours (:func:`settle`);
    ``cost`` is the price of entering a cell per cell length (inf = forbidden).
    Searched on the finite cells' bounding box, the only cells it can reach,
    straight into the field's own cells there."""
    h, w = cost.shape
    dist = np.full((h, w), np.inf)
    y0, y1, x0, x1 = finite_box(cost)
    if not (y0 <= gy < y1 and x0 <= gx < x1):
        return dist
    sub = cost[y0:y1, x0:x1]
    lo, hi = cost_span(sub)
    links = np.empty((3, sub.size), np.int32)
    no_targets = np.zeros((1, 1), np.int64)
    settle(sub, gy - y0, gx - x0, dist[y0:y1, x0:x1], no_targets, 0, links, lo, hi)
    return dist


def cost_to_go_reference(cost: np.ndarray, gy: int, gx: int) -> np.ndarray:
    """Plain twin of :func:`cost_to_go`: Dijkstra with a binary heap."""
    h, w = cost.shape
    dist = np.full((h, w), np.inf)
    if not np.isfinite(cost[gy, gx]):
        return dist
    dist[gy, gx] = 0.0
    heap = [(0.0, gy, gx)]
    while heap:
        d, y, x = heapq.heappop(heap)
        if d > dist[y, x]:
            continue
        for ny in range(max(y - 1, 0), min(y + 2, h)):
            for nx in range(max(x - 1, 0), min(x + 2, w)):
                if (ny, nx) == (y, x) or not np.isfinite(cost[ny, nx]):
                    continue
                nd = d + float(cost[ny, nx]) * (SQRT2 if ny != y and nx != x else 1.0)
                if nd < dist[ny, nx]:
                    dist[ny, nx] = nd
                    heapq.heappush(heap, (nd, ny, nx))
    return dist


def extract_path(dist: np.ndarray, start: tuple[int, int]) -> list[tuple[int, int]]:
    """Cells (iy, ix) from ``start`` down the cost-to-go field to its zero."""
    y, x = start
    if not np.isfinite(dist[y, x]):
        return []
    path = [(y, x)]
    h, w = dist.shape
    while dist[y, x] > 0:
        best, nxt = dist[y, x], None
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                ny, nx = y + dy, x + dx
                if (dy or dx) and 0 <= ny < h and 0 <= nx < w and dist[ny, nx] < best:
                    best, nxt = dist[ny, nx], (ny, nx)
        if nxt is None:
            break
        y, x = nxt
        path.append(nxt)
    return path


def navigation_cost(clearance: np.ndarray, robot_radius: float, comfort: float) -> np.ndarray:
    """Cells closer to walls than the robot radius are forbidden; closer than
    ``comfort`` cost more, so paths keep to the middle of rooms and doors."""
    cost = np.full(clearance.shape, np.inf)
    ok = clearance > robot_radius
    cost[ok] = 1.0 + 4.0 * np.clip((comfort - clearance[ok]) / comfort, 0.0, None)
    return cost


class PathFollower:
    """Pure pursuit over a metric path; returns the env's raw action."""

    def __init__(self, lookahead: float = 0.35, v_max: float = 0.4, w_max: float = 1.0) -> None:
        self.lookahead, self.v_max, self.w_max = lookahead, v_max, w_max
        self.path = np.zeros((0, 2))
        self._i = 0

    def set_path(self, points: np.ndarray) -> None:
        self.path = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        self._i = 0

    def done(self, pose: np.ndarray, tolerance: float = 0.15) -> bool:
        return len(self.path) == 0 or float(np.hypot(*(self.path[-1] - pose[:2]))) < tolerance

    def __call__(self, pose: np.ndarray) -> np.ndarray:
        if len(self.path) == 0:
            return np.zeros(2, np.float32)
        d = np.hypot(*(self.path[self._i :] - pose[:2]).T)
        self._i += int(np.argmin(d))  # progress along the path, never backwards
        ahead = np.flatnonzero(np.hypot(*(self.path[self._i :] - pose[:2]).T) >= self.lookahead)
        target = self.path[self._i + ahead[0]] if len(ahead) else self.path[-1]
        err = math.atan2(target[1] - pose[1], target[0] - pose[0]) - pose[2]
        err = math.atan2(math.sin(err), math.cos(err))
        w = float(np.clip(2.0 * err, -self.w_max, self.w_max))
        v = self.v_max * max(0.0, math.cos(err)) ** 3 if abs(err) < 1.2 else 0.0
        return np.array([v / self.v_max, w / self.w_max], np.float32)
