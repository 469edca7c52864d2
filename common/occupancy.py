"""Occupancy-grid mapping with known poses: the mapping core.

Cells count hits and visits and accumulate the hit points (as gmapping does, so
its scan matcher can use each cell's mean hit point). Occupancy = hits/visits;
a cell never visited is unknown. A beam marks the cells from the sensor to its
end free and its end cell hit when it returned before the usable range.

Three figures are kept incrementally, so a scan costs only the cells it
touches: known cells, known cells on the world's footprint (completeness) and
the map entropy in bits (Eq. 13 of the paper; an unknown cell holds 1 bit).

:func:`integrate_scan` is the numba kernel (reused per particle by the RBPF);
:func:`integrate_scan_reference` is its plain-Python twin for the tests.
"""

from __future__ import annotations

import math
from pathlib import Path

import numba as nb
import numpy as np

from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.world import FREE, OCCUPIED, UNKNOWN, World, save_world

KNOWN, KNOWN_FOOTPRINT, ENTROPY = 0, 1, 2  # indices into the stats vector
MATCH_FULLNESS = 0.1  # gmapping's fullness threshold: a cell a scan matcher may match
NO_FIELD = np.full((1, 1, 2), np.nan, dtype=np.float32)  # "no match field kept"
NO_MASK = np.zeros((1, 1), dtype=np.uint8)


def mask_shape(shape: tuple[int, int]) -> tuple[int, int]:
    """Shape of a match mask: one bit per cell, rows of whole bytes plus two
    bytes of padding so a reader may always load three bytes at once."""
    return shape[0], (shape[1] + 7) // 8 + 2


@nb.njit(cache=True, nogil=True)
def cell_entropy(hits, visits):
    """Binary entropy (bits) of a cell with occupancy hits/visits; 1 if unknown."""
    if visits == 0:
        return 1.0
    p = hits / visits
    if p <= 0.0 or p >= 1.0:
        return 0.0
    return -(p * math.log2(p) + (1.0 - p) * math.log2(1.0 - p))


@nb.njit(cache=True, nogil=True, inline="always")
def _touch(counts, sums, footprint, ix, iy, hit, hx, hy):
    """Count one observation of a cell; returns (d_known, d_known_footprint,
    d_entropy, changed) where ``changed`` says the cell's occupancy moved."""
    h, v = counts[iy, ix, 0], counts[iy, ix, 1]
    counts[iy, ix, 1] = v + 1
    new_cell = 1.0 if v == 0 else 0.0
    on_fp = new_cell if footprint[iy, ix] else 0.0
    if h == 0 and not hit:
        # Fast path (most cells): a never-hit cell goes to p = 0, entropy 0.
        return new_cell, on_fp, -new_cell, False
    before = cell_entropy(h, v)
    if hit:
        h += 1
        counts[iy, ix, 0] = h
        sums[iy, ix, 0] += hx
        sums[iy, ix, 1] += hy
    return new_cell, on_fp, cell_entropy(h, v + 1) - before, True


@nb.njit(cache=True, nogil=True)
def _refresh_field(field, mask, counts, sums, ix, iy):
    h = counts[iy, ix, 0]
    bit = np.uint8(1 << (ix & 7))
    if h > MATCH_FULLNESS * counts[iy, ix, 1]:
        field[iy, ix, 0] = sums[iy, ix, 0] / h
        field[iy, ix, 1] = sums[iy, ix, 1] / h
        mask[iy, ix >> 3] |= bit
    else:
        field[iy, ix, 0] = np.nan
        field[iy, ix, 1] = np.nan
        mask[iy, ix >> 3] &= ~bit


@nb.njit(cache=True, nogil=True)
def integrate_scan(
    counts,
    sums,
    footprint,
    field,
    mask,
    stats,
    ox,
    oy,
    res,
    px,
    py,
    pth,
    ranges,
    offsets,
    max_range,
    usable_range,
):
    """Update the grid with one scan taken at pose (px, py, pth).

    ``field`` (H, W, 2) float32, when not :data:`NO_FIELD`, is kept equal to
    each cell's mean hit point where fullness > 0.1 and NaN elsewhere: the one
    array a scan matcher reads (see :func:`match_field`); ``mask`` holds the
    same "matchable" flag as one bit per cell, small enough for the matcher to
    reject empty window cells from L1/L2 cache."""
    rows, cols = counts.shape[0], counts.shape[1]
    x0 = int(math.floor((px - ox) / res))
    y0 = int(math.floor((py - oy) / res))
    known = 0.0
    known_fp = 0.0
    entropy = 0.0
    # Cells whose occupancy changed; their match field is refreshed after the
    # scan (kept out of the traversal loop, which it would slow down).
    keep_field = field.shape[0] > 1
    changed = np.empty((ranges.shape[0] * 4 if keep_field else 1, 2), dtype=np.int32)
    n_changed = 0
    for b in range(ranges.shape[0]):
        r = ranges[b]
        if not (r > 0.0) or r > max_range:
            continue
        hit = r < usable_range and r < max_range
        d = r if hit else usable_range
        a = pth + offsets[b]
        ex = px + d * math.cos(a)
        ey = py + d * math.sin(a)
        x1 = int(math.floor((ex - ox) / res))
        y1 = int(math.floor((ey - oy) / res))
        # Bresenham from the sensor cell to the end cell (end cell handled below).
        dx = abs(x1 - x0)
        dy = -abs(y1 - y0)
        sx = 1 if x0 < x1 else -1
        sy = 1 if y0 < y1 else -1
        err = dx + dy
        x, y = x0, y0
        while x != x1 or y != y1:
            if 0 <= x < cols and 0 <= y < rows:
                k, f, e, c = _touch(counts, sums, footprint, x, y, False, 0.0, 0.0)
                if c and keep_field:
                    n_changed = _note(changed, n_changed, x, y, field, mask, counts, sums)
                known += k
                known_fp += f
                entropy += e
            e2 = 2 * err
            if e2 >= dy:
                err += dy
                x += sx
            if e2 <= dx:
                err += dx
                y += sy
        if hit and 0 <= x1 < cols and 0 <= y1 < rows:
            k, f, e, c = _touch(counts, sums, footprint, x1, y1, True, ex, ey)
            if keep_field:
                n_changed = _note(changed, n_changed, x1, y1, field, mask, counts, sums)
            known += k
            known_fp += f
            entropy += e
    stats[0] += known
    stats[1] += known_fp
    stats[2] += entropy
    for j in range(n_changed):
        _refresh_field(field, mask, counts, sums, changed[j, 0], changed[j, 1])


@nb.njit(cache=True, nogil=True)
def _note(changed, n, x, y, field, mask, counts, sums):
    """Remember a changed cell; when the list is full, refresh it right away."""
    if n < changed.shape[0]:
        changed[n, 0] = x
        changed[n, 1] = y
        return n + 1
    _refresh_field(field, mask, counts, sums, x, y)
    return n


def match_field(hits, visits, sum_x, sum_y) -> np.ndarray:
    """The match field from the counts alone (reference for the kept one)."""
    field = np.full((*hits.shape, 2), np.nan, dtype=np.float32)
    ok = hits > MATCH_FULLNESS * visits
    field[ok, 0] = sum_x[ok] / hits[ok]
    field[ok, 1] = sum_y[ok] / hits[ok]
    return field


def line_cells(x0: int, y0: int, x1: int, y1: int):
    """Cells of the Bresenham line from (x0, y0) up to, not including, (x1, y1)."""
    dx, dy = abs(x1 - x0), -abs(y1 - y0)
    sx, sy = (1 if x0 < x1 else -1), (1 if y0 < y1 else -1)
    err, x, y = dx + dy, x0, y0
    while (x, y) != (x1, y1):
        yield x, y
        e2 = 2 * err
        if e2 >= dy:
            err, x = err + dy, x + sx
        if e2 <= dx:
            err, y = err + dx, y + sy


def integrate_scan_reference(grid: OccupancyGrid, pose, ranges, offsets, max_range, usable_range):
    """Plain-Python twin of :func:`integrate_scan` (stats recomputed from scratch)."""
    rows, cols = grid.hits.shape
    ox, oy = grid.origin
    res = grid.resolution
    px, py, pth = (float(v) for v in pose)
    start = (math.floor((px - ox) / res), math.floor((py - oy) / res))
    for r, off in zip(ranges, offsets, strict=True):
        if not (r > 0.0) or r > max_range:
            continue
        hit = r < usable_range and r < max_range
        d = r if hit else usable_range
        ex, ey = px + d * math.cos(pth + off), py + d * math.sin(pth + off)
        end = (math.floor((ex - ox) / res), math.floor((ey - oy) / res))
        for x, y in line_cells(*start, *end):
            if 0 <= x < cols and 0 <= y < rows:
                grid.visits[y, x] += 1
        if hit and 0 <= end[0] < cols and 0 <= end[1] < rows:
            grid.visits[end[1], end[0]] += 1
            grid.hits[end[1], end[0]] += 1
            grid.sum_x[end[1], end[0]] += ex
            grid.sum_y[end[1], end[0]] += ey
    grid.recompute_stats()


class CellViews:
    """Named views into interleaved ``counts`` (hits, visits) and ``sums``
    (hit point x, y) arrays, for one map or a stack of them."""

    counts: np.ndarray
    sums: np.ndarray

    @property
    def hits(self) -> np.ndarray:
        return self.counts[..., 0]

    @property
    def visits(self) -> np.ndarray:
        return self.counts[..., 1]

    @property
    def sum_x(self) -> np.ndarray:
        return self.sums[..., 0]

    @property
    def sum_y(self) -> np.ndarray:
        return self.sums[..., 1]


class OccupancyGrid(CellViews):
    """A count-based occupancy grid in a fixed frame (the world's, here)."""

    def __init__(
        self,
        shape: tuple[int, int],
        resolution: float,
        origin: tuple[float, float],
        footprint: np.ndarray | None = None,
        occupied_threshold: float = 0.6,
    ) -> None:
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        self.occupied_threshold = occupied_threshold
        # hits and visits side by side: a beam's traversal touches one cache
        # line per cell instead of two.
        self.counts = np.zeros((*shape, 2), dtype=np.int32)
        self.sums = np.zeros((*shape, 2), dtype=np.float64)  # sum of hit points x, y
        if footprint is None:  # none: no cell counts (zeros, allocated lazily)
            self.footprint, self.footprint_cells = np.zeros(shape, dtype=np.uint8), 0
        elif footprint.shape != tuple(shape):
            raise ConfigError(f"footprint shape {footprint.shape} != grid shape {shape}")
        else:
            self.footprint = np.ascontiguousarray(footprint, dtype=np.uint8)
            self.footprint_cells = int(self.footprint.sum())
        self.stats = np.array([0.0, 0.0, float(shape[0] * shape[1])])

    @classmethod
    def for_world(cls, world: World, start_index: int = 0, **kwargs) -> OccupancyGrid:
        """A grid aligned with ``world`` that measures completeness on its footprint."""
        return cls(
            world.shape, world.resolution, world.origin, world.footprint(start_index), **kwargs
        )

    def reset(self) -> None:
        self.counts.fill(0)
        self.sums.fill(0)
        self.stats[:] = (0.0, 0.0, float(self.hits.size))

    def integrate(self, pose, ranges, offsets, max_range: float, usable_range: float) -> None:
        integrate_scan(
            self.counts,
            self.sums,
            self.footprint,
            NO_FIELD,
            NO_MASK,
            self.stats,
            self.origin[0],
            self.origin[1],
            self.resolution,
            float(pose[0]),
            float(pose[1]),
            float(pose[2]),
            ranges,
            offsets,
            max_range,
            usable_range,
        )

    def recompute_stats(self) -> None:
        """Stats from the counts alone (used by the reference twin and tests)."""
        known = self.visits > 0
        p = np.where(known, self.hits / np.maximum(self.visits, 1), 0.5)
        with np.errstate(divide="ignore", invalid="ignore"):
            h = -(p * np.log2(p) + (1 - p) * np.log2(1 - p))
        h = np.nan_to_num(h, nan=0.0)
        self.stats[:] = (known.sum(), (known & self.footprint.astype(bool)).sum(), h.sum())

    @property
    def known_cells(self) -> int:
        return int(self.stats[KNOWN])

    @property
    def entropy(self) -> float:
        """Map entropy in bits."""
        return float(self.stats[ENTROPY])

    def completeness(self) -> float:
        """Known footprint cells / footprint cells (the contract's definition)."""
        return self.stats[KNOWN_FOOTPRINT] / max(self.footprint_cells, 1)

    def occupancy(self) -> np.ndarray:
        """hits/visits per cell, NaN where unknown."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.visits > 0, self.hits / self.visits, np.nan)

    def known(self) -> np.ndarray:
        return self.visits > 0

    def occupied(self) -> np.ndarray:
        return (self.visits > 0) & (self.hits > self.occupied_threshold * self.visits)

    def cells(self) -> np.ndarray:
        """map_server view: FREE / OCCUPIED / UNKNOWN (occupied above the threshold)."""
        out = np.full(self.hits.shape, UNKNOWN, dtype=np.int8)
        out[self.known()] = FREE
        out[self.occupied()] = OCCUPIED
        return out

    def save(self, yaml_path: str | Path, name: str = "map") -> Path:
        """Export as map_server YAML + PGM."""
        world = World(name, self.cells(), self.resolution, self.origin, np.zeros((0, 3)))
        return save_world(world, yaml_path)


Cells = tuple[slice, slice]  # (rows, columns) of a grid


def cell_overlap(world: World, grid: OccupancyGrid) -> tuple[Cells, Cells]:
    """Where ``world``'s and ``grid``'s cells coincide: ``(world's (rows, cols),
    grid's (rows, cols))``, empty slices when they do not. Both grids share the
    cell size; their origins may differ by whole cells (a SLAM map has a margin)."""
    if abs(grid.resolution - world.resolution) > 1e-9:
        raise ConfigError(
            f"map resolution {grid.resolution} != world resolution {world.resolution}"
        )
    dx = round((world.origin[0] - grid.origin[0]) / world.resolution)
    dy = round((world.origin[1] - grid.origin[1]) / world.resolution)
    h, w = world.shape
    gh, gw = grid.hits.shape
    y0, x0 = max(dy, 0), max(dx, 0)
    y1, x1 = max(min(dy + h, gh), y0), max(min(dx + w, gw), x0)  # empty: no overlap
    return (slice(y0 - dy, y1 - dy), slice(x0 - dx, x1 - dx)), (slice(y0, y1), slice(x0, x1))


def aligned_masks(world: World, grid: OccupancyGrid) -> tuple[np.ndarray, np.ndarray]:
    """(known, occupied) of ``grid`` in ``world``'s cells (:func:`cell_overlap`)."""
    on_world, on_grid = cell_overlap(world, grid)
    known = np.zeros(world.shape, dtype=bool)
    occupied = np.zeros(world.shape, dtype=bool)
    known[on_world] = grid.visits[on_grid] > 0
    occupied[on_world] = grid.occupied()[on_grid]
    return known, occupied


def completeness_on(world: World, grid: OccupancyGrid, start_index: int = 0) -> float:
    """The contract's completeness of any map against the world's footprint."""
    known, _ = aligned_masks(world, grid)
    fp = world.footprint(start_index)
    return float((known & fp).sum() / fp.sum())
