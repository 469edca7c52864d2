"""Frontier sectors: where the unexplored map lies, as the policy sees it.

The paper's state (Eq. 8) holds the scan and the pose but nothing about which
parts of the apartment are still unseen, so a policy trained on one flat can
only learn *that* flat's route (``results/ANALYSIS.md``). Planners that map
unknown flats read that from the map: frontier exploration walks to the
nearest boundary between known free space and unknown space, and the learned
explorers that generalise (ARiADNE, Chen et al. 2019) feed the map itself to
the network. This observation is the compact middle: for each of N sectors
around the robot's heading, the length of the shortest free path from the
robot to a frontier that lies in that sector.

- The map is the env's own, integrated at the *estimated* pose with the
  scan (ground truth with known poses, the RBPF's estimate with SLAM), so the
  observation is computed the same way in training and at test time, and
  nothing extra crosses the wire.
- Search cells: blocks of ``block`` x ``block`` map cells (0.2 m). A block is
  known when any of its cells was seen, free when known and none of its
  cells is above ``free_threshold`` (hits / visits; the frontier explorer's
  0.25). On the map cells themselves, the unseen wedges between two beams of
  one scan (4.5 deg apart: wider than a 0.05 m cell beyond 0.6 m) would be
  frontiers all around the robot; blocks close them out to 2.5 m.
- Frontier: an unknown block with a free 4-neighbour, in an 8-connected
  group at least ``min_frontier_size`` long (explore_lite's 0.5 m).
- Clearance (off by default): with ``clearance`` C > 0 metres, a free block
  is passable only when its centre keeps C from the centre of every solid
  map cell (:func:`clear_blocks`), so a gap the robot cannot drive through
  without coming closer than C to a wall (C = the crash distance) is closed
  to the searches, as a costmap's inflation closes it to a planner. Blocks
  are 0.2 m apart, so a gap of 2 C + 0.25 m or more always stays open (a
  0.8 m door at C = 0.25 m); narrower ones may close.
- Path length: a breadth-first search over free (passable) 8-neighbours from
  the robot's block, one block per step, so a frontier behind a wall is as far as the way
  round it (diagonals count one block: up to 29 % short).
- Sector of a frontier cell: its bearing from the robot, relative to the
  heading, counter-clockwise from straight ahead, ``2 pi / N`` wide, sector 0
  centred on straight ahead.
- Value: path length / ``cap`` metres, capped at 1; 1 also means "no
  frontier reachable in this sector".

:func:`frontier_sectors` and :func:`clear_blocks` are the numba kernels;
:func:`frontier_sectors_reference` and :func:`clear_blocks_reference` their
plain-Python twins (the tests hold them equal).
"""

from __future__ import annotations

import math
from collections import deque

import numba as nb
import numpy as np

from curiosity_mapper.actors.frontier import label_frontiers, label_frontiers_reference
from curiosity_mapper.actors.frontier_field import FrontierDistance
from curiosity_mapper.actors.map_crop import MapCrop
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.common.world import World

FREE_THRESHOLD = 0.25  # hits / visits at or below which a seen cell is free
MIN_FRONTIER_SIZE = 0.5  # metres of frontier below which a group is ignored
BLOCK = 4  # map cells per side of a search cell (0.2 m on the 0.05 m maps)


@nb.njit(cache=True, nogil=True)
def frontier_cells(hits, visits, free_threshold, block):
    """(free, frontier, solid) masks on cells of ``block`` x ``block`` map
    cells: a block is known when any of its cells is seen, free when known
    with no cell above ``free_threshold`` (hits / visits), solid when known
    and not free; frontier = unknown with a free 4-neighbour."""
    h, w = visits.shape
    bh, bw = (h + block - 1) // block, (w + block - 1) // block
    known = np.zeros((bh, bw), dtype=np.bool_)
    solid = np.zeros((bh, bw), dtype=np.bool_)
    for y in range(h):
        for x in range(w):
            v = visits[y, x]
            if v > 0:
                known[y // block, x // block] = True
                if hits[y, x] > free_threshold * v:
                    solid[y // block, x // block] = True
    free = known & ~solid
    frontier = np.zeros((bh, bw), dtype=np.bool_)
    for y in range(bh):
        for x in range(bw):
            if known[y, x]:
                continue
            if (
                (y > 0 and free[y - 1, x])
                or (y + 1 < bh and free[y + 1, x])
                or (x > 0 and free[y, x - 1])
                or (x + 1 < bw and free[y, x + 1])
            ):
                frontier[y, x] = True
    return free, frontier, solid


@nb.njit(cache=True, nogil=True)
def clear_blocks(free, hits, visits, free_threshold, block, res, clearance):
    """Which ``free`` blocks (of ``block`` x ``block`` cells of ``res`` m) have
    their centre at least ``clearance`` metres from the centre of every solid
    cell (seen, hits above ``free_threshold`` x visits).

    A summed-area table of the solid cells answers most blocks at once: a
    block whose search window holds no solid cell is clear, and only the
    blocks near walls check their window cell by cell."""
    h, w = visits.shape
    bh, bw = free.shape
    solid = np.zeros((h, w), dtype=np.bool_)
    table = np.zeros((h + 1, w + 1), dtype=np.int32)
    for y in range(h):
        run = 0
        for x in range(w):
            v = visits[y, x]
            if v > 0 and hits[y, x] > free_threshold * v:
                solid[y, x] = True
                run += 1
            table[y + 1, x + 1] = table[y, x + 1] + run
    reach = (clearance / res) ** 2  # squared, in cells
    r = int(clearance / res) + 2
    clear = np.zeros((bh, bw), dtype=np.bool_)
    for by in range(bh):
        for bx in range(bw):
            if not free[by, bx]:
                continue
            yc, xc = by * block + 0.5 * block, bx * block + 0.5 * block
            y0, x0 = max(0, int(yc) - r), max(0, int(xc) - r)
            y1, x1 = min(h, int(yc) + r + 1), min(w, int(xc) + r + 1)
            if table[y1, x1] - table[y0, x1] - table[y1, x0] + table[y0, x0] == 0:
                clear[by, bx] = True
                continue
            ok = True
            for y in range(y0, y1):
                for x in range(x0, x1):
                    if solid[y, x]:
                        dy, dx = y + 0.5 - yc, x + 0.5 - xc
                        if dy * dy + dx * dx < reach:
                            ok = False
                            break
                if not ok:
                    break
            clear[by, bx] = ok
    return clear


@nb.njit(cache=True, nogil=True)
def sector_distances(free, frontier, cy, cx, rx, ry, theta, res, ox, oy, out):
    """Breadth-first search over free 8-neighbours from cell (cy, cx); each
    frontier cell reached (one step beyond a free cell) lowers its sector's
    entry of ``out`` (metres, +inf where none) to its path length. (rx, ry):
    the robot's position, theta its heading; (ox, oy): the grid's origin."""
    h, w = free.shape
    n = out.shape[0]
    out[:] = np.inf
    if cy < 0 or cx < 0 or cy >= h or cx >= w:
        return
    steps = np.full((h, w), -1, dtype=np.int32)
    queue = np.empty(h * w, dtype=np.int64)
    steps[cy, cx] = 0
    queue[0] = cy * w + cx
    head, tail = 0, 1
    width = 2.0 * math.pi / n
    while head < tail:
        cell = queue[head]
        head += 1
        y, x = cell // w, cell % w
        s = steps[y, x] + 1
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                ny, nx = y + dy, x + dx
                if (dy == 0 and dx == 0) or ny < 0 or nx < 0 or ny >= h or nx >= w:
                    continue
                if steps[ny, nx] >= 0:
                    continue
                if frontier[ny, nx]:
                    steps[ny, nx] = s  # reached; not expanded (it is unknown)
                    px = ox + (nx + 0.5) * res - rx
                    py = oy + (ny + 0.5) * res - ry
                    bearing = math.atan2(py, px) - theta + 0.5 * width
                    k = int(math.floor((bearing % (2.0 * math.pi)) / width)) % n
                    d = s * res
                    if d < out[k]:
                        out[k] = d
                elif free[ny, nx]:
                    steps[ny, nx] = s
                    queue[tail] = ny * w + nx
                    tail += 1


def _large_groups(frontier: np.ndarray, min_cells: int, label) -> np.ndarray:
    """``frontier`` without the 8-connected groups of fewer than ``min_cells``."""
    labels, count = label(frontier)
    if count == 0:
        return frontier
    sizes = np.bincount(labels[labels >= 0], minlength=count)
    return frontier & (labels >= 0) & (sizes[np.maximum(labels, 0)] >= min_cells)


def frontier_sectors(
    grid: OccupancyGrid,
    pose: np.ndarray,
    n: int,
    cap: float,
    free_threshold: float = FREE_THRESHOLD,
    min_frontier_size: float = MIN_FRONTIER_SIZE,
    block: int = BLOCK,
    clearance: float = 0.0,
) -> np.ndarray:
    """The N sector values in [0, 1] for ``pose`` on ``grid`` (module docstring)."""
    free, frontier, _ = block_masks(grid, free_threshold, min_frontier_size, block)
    free = passable_blocks(grid, free, clearance, free_threshold, block)
    return _sectors(free, frontier, grid, pose, n, cap, grid.resolution * block)


def block_masks(
    grid: OccupancyGrid,
    free_threshold: float = FREE_THRESHOLD,
    min_frontier_size: float = MIN_FRONTIER_SIZE,
    block: int = BLOCK,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(free, frontier, solid) search blocks of ``grid``, frontier groups below
    ``min_frontier_size`` dropped: what the sectors and the field search."""
    free, frontier, solid = frontier_cells(grid.hits, grid.visits, free_threshold, block)
    res = grid.resolution * block
    frontier = _large_groups(frontier, _min_cells(min_frontier_size, res), label_frontiers)
    return free, frontier, solid


def passable_blocks(
    grid: OccupancyGrid,
    free: np.ndarray,
    clearance: float,
    free_threshold: float = FREE_THRESHOLD,
    block: int = BLOCK,
) -> np.ndarray:
    """``free`` without the blocks closer than ``clearance`` metres to a solid
    cell (module docstring); ``free`` itself when ``clearance`` is 0."""
    if clearance <= 0:
        return free
    return clear_blocks(
        free, grid.hits, grid.visits, free_threshold, block, grid.resolution, clearance
    )


def _sectors(free, frontier, grid, pose, n, cap, res) -> np.ndarray:
    out = np.empty(n, dtype=np.float64)
    if n == 0:
        return out.astype(np.float32)
    cx, cy = _cell(grid.origin, res, pose)
    ox, oy = grid.origin
    sector_distances(
        free, frontier, cy, cx, float(pose[0]), float(pose[1]), float(pose[2]),
        res, ox, oy, out,
    )  # fmt: skip
    return np.minimum(out / cap, 1.0).astype(np.float32)


def block_masks_reference(
    grid: OccupancyGrid, free_threshold: float, min_frontier_size: float, block: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plain twin of :func:`frontier_cells` followed by the group-size filter:
    (free, frontier, solid) on ``block`` x ``block`` cells."""
    visits = grid.visits
    fh, fw = visits.shape
    h, w = -(-fh // block), -(-fw // block)
    seen = np.zeros((h * block, w * block), dtype=bool)
    above = np.zeros_like(seen)
    seen[:fh, :fw] = visits > 0
    above[:fh, :fw] = seen[:fh, :fw] & (grid.hits > free_threshold * visits)
    known = seen.reshape(h, block, w, block).any(axis=(1, 3))
    solid = known & above.reshape(h, block, w, block).any(axis=(1, 3))
    free = known & ~solid
    frontier = np.zeros((h, w), dtype=bool)
    for y, x in zip(*np.nonzero(~known), strict=True):
        for ny, nx in ((y - 1, x), (y + 1, x), (y, x - 1), (y, x + 1)):
            if 0 <= ny < h and 0 <= nx < w and free[ny, nx]:
                frontier[y, x] = True
    res = grid.resolution * block
    frontier = _large_groups(
        frontier, _min_cells(min_frontier_size, res), label_frontiers_reference
    )
    return free, frontier, solid


def clear_blocks_reference(
    free: np.ndarray, grid: OccupancyGrid, free_threshold: float, block: int, clearance: float
) -> np.ndarray:
    """Plain twin of :func:`clear_blocks`."""
    solid = np.argwhere((grid.visits > 0) & (grid.hits > free_threshold * grid.visits))
    centres = solid + 0.5  # (row, column) of each solid cell's centre, in cells
    reach = (clearance / grid.resolution) ** 2
    clear = np.zeros_like(free)
    for by, bx in zip(*np.nonzero(free), strict=True):
        mid = np.array([by * block + 0.5 * block, bx * block + 0.5 * block])
        clear[by, bx] = not (((centres - mid) ** 2).sum(axis=1) < reach).any()
    return clear


def frontier_sectors_reference(
    grid: OccupancyGrid,
    pose: np.ndarray,
    n: int,
    cap: float,
    free_threshold: float = FREE_THRESHOLD,
    min_frontier_size: float = MIN_FRONTIER_SIZE,
    block: int = BLOCK,
    clearance: float = 0.0,
) -> np.ndarray:
    """Plain twin of :func:`frontier_sectors`."""
    free, frontier, _ = block_masks_reference(grid, free_threshold, min_frontier_size, block)
    if clearance > 0:
        free = clear_blocks_reference(free, grid, free_threshold, block, clearance)
    h, w = free.shape
    res = grid.resolution * block
    best = [math.inf] * n
    cx, cy = _cell(grid.origin, res, pose)
    if 0 <= cy < h and 0 <= cx < w:
        width = 2 * math.pi / n
        steps = {(cy, cx): 0}
        queue = deque([(cy, cx)])
        while queue:
            y, x = queue.popleft()
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    ny, nx = y + dy, x + dx
                    if (dy, dx) == (0, 0) or not (0 <= ny < h and 0 <= nx < w):
                        continue
                    if (ny, nx) in steps or not (frontier[ny, nx] or free[ny, nx]):
                        continue
                    steps[ny, nx] = steps[y, x] + 1
                    if frontier[ny, nx]:
                        px = grid.origin[0] + (nx + 0.5) * res - pose[0]
                        py = grid.origin[1] + (ny + 0.5) * res - pose[1]
                        bearing = (math.atan2(py, px) - pose[2] + width / 2) % (2 * math.pi)
                        k = int(bearing // width) % n
                        best[k] = min(best[k], steps[ny, nx] * res)
                    else:
                        queue.append((ny, nx))
    return np.minimum(np.array(best) / cap, 1.0).astype(np.float32)


def _cell(origin: tuple[float, float], res: float, pose: np.ndarray) -> tuple[int, int]:
    return (
        int(math.floor((pose[0] - origin[0]) / res)),
        int(math.floor((pose[1] - origin[1]) / res)),
    )


def _min_cells(size: float, res: float) -> int:
    return max(1, int(round(size / res)))


class FrontierMap:
    """The env's own map for the frontier sectors, the frontier field
    (:mod:`~curiosity_mapper.actors.frontier_field`) and the egocentric crop
    (:mod:`~curiosity_mapper.actors.map_crop`), integrated at the estimate; one
    set of block masks serves the sectors and the field (with ``clearance``
    above 0, both search only the passable blocks). With ``cost`` it also
    keeps :attr:`cost`, the path cost from the last observed pose to the
    nearest frontier (metres, +inf: none reachable), the explored stop's
    input."""

    def __init__(
        self,
        sectors: int,
        cap: float,
        field: int = 0,
        cost: bool = False,
        crop: int = 0,
        crop_cell: float = 0.1,
        clearance: float = 0.0,
    ) -> None:
        self.n, self.cap, self.field, self.want_cost = sectors, cap, field, cost
        self.clearance = clearance  # metres a passable block keeps from walls (0: off)
        self.crop = MapCrop(crop, crop_cell, FREE_THRESHOLD) if crop else None
        self.grid: OccupancyGrid | None = None
        self._key: tuple | None = None
        self.cost = math.inf

    def reset(self, world: World, start_index: int) -> None:
        key = (id(world), start_index)
        if self.grid is None or self._key != key:
            self.grid = OccupancyGrid.for_world(world, start_index)
            self._key = key
        else:
            self.grid.reset()
        self.cost = math.inf

    def observe(
        self, pose, ranges, offsets, max_range: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integrate one scan at ``pose``, then (sector values, field values,
        crop values) there (each empty when off)."""
        grid = self.grid
        grid.integrate(pose, ranges, offsets, max_range, max_range)
        none = np.zeros(0, np.float32)
        crop = self.crop(grid, pose) if self.crop is not None else none
        if not (self.n or self.field or self.want_cost):
            return none, none, crop
        free, frontier, solid = block_masks(grid)
        free = passable_blocks(grid, free, self.clearance)
        res = grid.resolution * BLOCK
        sectors = _sectors(free, frontier, grid, pose, self.n, self.cap, res)
        field = none
        if self.field or self.want_cost:
            distance = FrontierDistance(free, frontier, solid, res, grid.origin)
            if self.field:
                field = distance.slopes(pose, self.field)
            if self.want_cost:
                self.cost = distance.cost(pose)
        return sectors, field, crop
