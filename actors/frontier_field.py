"""Frontier field: which way is downhill to the unexplored map.

The frontier sectors (:mod:`~curiosity_mapper.actors.map_sectors`) say how far
the nearest frontier is in each bearing, but a bearing is not a way to drive:
a frontier behind a wall lies in the wall's sector, and the way to it starts
through a door in another one. A frontier explorer reads the way from a
distance field over the map (the navigation function of explore_lite's
global planner). This observation hands the policy the local slope of such a
field, the part a reactive controller can use:

- Field: the cost of the cheapest path over free search blocks (0.2 m, the
  sectors' blocks) from each block to the nearest frontier block (Dijkstra
  from every frontier at once, 8-connected, diagonals cost sqrt 2 and may
  not cut a corner of a block that is neither free nor frontier). Entering a
  free block that touches a solid one costs ``wall_cost`` times as much, so
  the cheapest way keeps off walls and goes through the middle of a door,
  as a costmap's inflation makes a planner's path do. Only the blocks
  touching a wall cost more: a wider margin also costs the middle of a
  narrow door, and it crashed more (``docs/log/removed-options.md``).
- Value for each of G directions around the heading (counter-clockwise from
  straight ahead, ``2 pi / G`` apart): the field at the block ``probe``
  metres away in that direction, minus the field at the robot's block, over
  ``probe``, clipped to [-1, 1]. About -1 is straight downhill (towards the
  nearest frontier along the way to it), +1 uphill, and +1 also where the
  probe is not free or nothing is reachable (a wall, unknown space with no
  frontier, a map with no frontier left).
- Same map and blocks as the sectors: the env's own, integrated at the
  *estimated* pose, so training and test compute it alike; "free" blocks are
  the ones the sectors search (with a clearance, only the passable ones:
  :func:`~curiosity_mapper.actors.map_sectors.passable_blocks`).

:func:`field_probes` (over :func:`distance_field` and :func:`cost_here`) is
the numba kernel; :func:`field_and_cost_reference` its plain-Python twin (the
tests hold them equal).
"""

from __future__ import annotations

import heapq
import math

import numba as nb
import numpy as np

SQRT2 = math.sqrt(2.0)
WALL_COST = 3.0  # cost factor of entering a free block next to a solid one
PROBE = 0.4  # metres from the robot at which the field is read


@nb.njit(cache=True, nogil=True)
def wall_factors(free, solid, wall_cost):
    """The cost factor of entering each block: ``wall_cost`` for a free block
    with a solid one among its 8 neighbours, 1 elsewhere."""
    h, w = free.shape
    factor = np.ones((h, w), dtype=np.float64)
    for y in range(h):
        for x in range(w):
            if not free[y, x]:
                continue
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    ny, nx = y + dy, x + dx
                    if 0 <= ny < h and 0 <= nx < w and solid[ny, nx]:
                        factor[y, x] = wall_cost
    return factor


@nb.njit(cache=True, nogil=True)
def distance_field(free, frontier, solid, wall_cost, dist):
    """Fill ``dist`` (blocks; +inf unreachable) with the cheapest path cost
    from each block to the nearest frontier block (module docstring)."""
    h, w = free.shape
    factor = wall_factors(free, solid, wall_cost)
    dist[:, :] = np.inf
    heap = [(0.0, np.int64(0))]
    heap.pop()
    for y in range(h):
        for x in range(w):
            if frontier[y, x]:
                dist[y, x] = 0.0
                heap.append((0.0, np.int64(y * w + x)))
    heapq.heapify(heap)
    while len(heap) > 0:
        d, cell = heapq.heappop(heap)
        y, x = cell // w, cell % w
        if d > dist[y, x]:
            continue
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                ny, nx = y + dy, x + dx
                if (dy == 0 and dx == 0) or ny < 0 or nx < 0 or ny >= h or nx >= w:
                    continue
                if not free[ny, nx]:
                    continue
                step = 1.0
                if dy != 0 and dx != 0:
                    if not (free[y + dy, x] or frontier[y + dy, x]):
                        continue
                    if not (free[y, x + dx] or frontier[y, x + dx]):
                        continue
                    step = SQRT2
                nd = d + step * factor[ny, nx]
                if nd < dist[ny, nx]:
                    dist[ny, nx] = nd
                    heapq.heappush(heap, (nd, np.int64(ny * w + nx)))


@nb.njit(cache=True, nogil=True)
def cost_here(dist, rx, ry, res, ox, oy):
    """``dist`` at the block holding (rx, ry), in blocks; where that block is
    not free (the robot touches a wall), its cheapest neighbour's plus the
    step to it; +inf off the map or where nothing is reachable."""
    h, w = dist.shape
    cx = int(math.floor((rx - ox) / res))
    cy = int(math.floor((ry - oy) / res))
    here = np.inf
    if 0 <= cy < h and 0 <= cx < w:
        here = dist[cy, cx]
        if not here < np.inf:
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    ny, nx = cy + dy, cx + dx
                    if (dy == 0 and dx == 0) or ny < 0 or nx < 0 or ny >= h or nx >= w:
                        continue
                    step = SQRT2 if dy != 0 and dx != 0 else 1.0
                    if dist[ny, nx] + step < here:
                        here = dist[ny, nx] + step
    return here


@nb.njit(cache=True, nogil=True)
def field_probes(dist, rx, ry, theta, res, ox, oy, probe, out):
    """The G slopes of ``dist`` around (rx, ry) facing ``theta`` into ``out``."""
    h, w = dist.shape
    g = out.shape[0]
    here = cost_here(dist, rx, ry, res, ox, oy)
    for k in range(g):
        out[k] = 1.0
        if not here < np.inf:
            continue
        a = theta + 2.0 * math.pi * k / g
        px = int(math.floor((rx + probe * math.cos(a) - ox) / res))
        py = int(math.floor((ry + probe * math.sin(a) - oy) / res))
        if px < 0 or py < 0 or py >= h or px >= w or not dist[py, px] < np.inf:
            continue
        out[k] = min(1.0, max(-1.0, (dist[py, px] - here) * res / probe))


class FrontierDistance:
    """One distance field over one set of block masks, read two ways: the
    G slopes around a pose (the observation) and the path cost from the pose
    to the nearest frontier (what the env's explored stop reads)."""

    def __init__(
        self,
        free: np.ndarray,
        frontier: np.ndarray,
        solid: np.ndarray,
        res: float,
        origin: tuple[float, float],
        wall_cost: float = WALL_COST,
    ) -> None:
        self.res, self.origin = res, origin
        self.dist = np.empty(free.shape, dtype=np.float64)
        distance_field(free, frontier, solid, wall_cost, self.dist)

    def slopes(self, pose: np.ndarray, g: int, probe: float = PROBE) -> np.ndarray:
        """The G field values in [-1, 1] around ``pose`` (module docstring)."""
        out = np.empty(g, dtype=np.float64)
        ox, oy = self.origin
        x, y, theta = (float(v) for v in pose[:3])
        field_probes(self.dist, x, y, theta, self.res, ox, oy, probe, out)
        return out.astype(np.float32)

    def cost(self, pose: np.ndarray) -> float:
        """Path cost from ``pose`` to the nearest frontier, metres (a block near
        a wall counts up to ``wall_cost`` times its length); +inf: none reachable."""
        ox, oy = self.origin
        here = cost_here(self.dist, float(pose[0]), float(pose[1]), self.res, ox, oy)
        return float(here * self.res)


def frontier_field(
    free: np.ndarray,
    frontier: np.ndarray,
    solid: np.ndarray,
    pose: np.ndarray,
    g: int,
    res: float,
    origin: tuple[float, float],
    probe: float = PROBE,
    wall_cost: float = WALL_COST,
) -> np.ndarray:
    """The G field values in [-1, 1] for ``pose`` on block masks of ``res`` metres."""
    distance = FrontierDistance(free, frontier, solid, res, origin, wall_cost)
    return distance.slopes(pose, g, probe)


def frontier_field_reference(
    free: np.ndarray,
    frontier: np.ndarray,
    solid: np.ndarray,
    pose: np.ndarray,
    g: int,
    res: float,
    origin: tuple[float, float],
    probe: float = PROBE,
    wall_cost: float = WALL_COST,
) -> np.ndarray:
    """Plain twin of :func:`frontier_field`."""
    slopes, _ = field_and_cost_reference(
        free, frontier, solid, pose, g, res, origin, probe, wall_cost
    )
    return slopes


_AROUND = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dy, dx) != (0, 0)]


def _distance_reference(free, frontier, solid, wall_cost) -> dict[tuple[int, int], float]:
    """Plain twin of :func:`distance_field`: the reachable blocks' path costs."""
    h, w = free.shape
    factor = {}  # free blocks touching a solid one
    for y, x in zip(*np.nonzero(free), strict=True):
        if solid[max(0, y - 1) : y + 2, max(0, x - 1) : x + 2].any():
            factor[y, x] = wall_cost
    dist = {(int(y), int(x)): 0.0 for y, x in zip(*np.nonzero(frontier), strict=True)}
    heap = [(0.0, y * w + x) for y, x in dist]
    heapq.heapify(heap)
    while heap:
        d, cell = heapq.heappop(heap)
        y, x = divmod(cell, w)
        if d > dist[y, x]:
            continue
        for dy, dx in _AROUND:
            ny, nx = y + dy, x + dx
            if not (0 <= ny < h and 0 <= nx < w) or not free[ny, nx]:
                continue
            step = 1.0
            if dy and dx:
                passable = (free[y + dy, x] or frontier[y + dy, x]) and (
                    free[y, x + dx] or frontier[y, x + dx]
                )
                if not passable:
                    continue
                step = SQRT2
            step *= factor.get((ny, nx), 1.0)
            if d + step < dist.get((ny, nx), math.inf):
                dist[ny, nx] = d + step
                heapq.heappush(heap, (d + step, ny * w + nx))
    return dist


def field_and_cost_reference(
    free, frontier, solid, pose, g, res, origin, probe=PROBE, wall_cost=WALL_COST
):
    """Plain twin of :class:`FrontierDistance`: (the G slopes, the path cost
    in metres) at ``pose``."""
    h, w = free.shape
    pose = [float(v) for v in pose]  # the kernel takes doubles whatever the input
    dist = _distance_reference(free, frontier, solid, wall_cost)

    def inside(y: int, x: int) -> bool:
        return 0 <= y < h and 0 <= x < w

    def at(y: int, x: int) -> float:
        return dist.get((y, x), math.inf) if inside(y, x) else math.inf

    cx = math.floor((pose[0] - origin[0]) / res)
    cy = math.floor((pose[1] - origin[1]) / res)
    here = at(cy, cx)  # the twin of cost_here
    if inside(cy, cx) and here == math.inf:
        for dy, dx in _AROUND:
            here = min(here, at(cy + dy, cx + dx) + (SQRT2 if dy and dx else 1.0))
    out = []  # the twin of field_probes
    for k in range(g):
        a = pose[2] + 2.0 * math.pi * k / g
        px = math.floor((pose[0] + probe * math.cos(a) - origin[0]) / res)
        py = math.floor((pose[1] + probe * math.sin(a) - origin[1]) / res)
        there = at(py, px)
        if here == math.inf or there == math.inf:
            out.append(1.0)
        else:
            out.append(min(1.0, max(-1.0, (there - here) * res / probe)))
    return np.array(out, dtype=np.float32), float(here * res)
