"""The egocentric map crop: the env's own map around the robot, in its frame.

The frontier sectors and the field (:mod:`~curiosity_mapper.actors.map_sectors`,
:mod:`~curiosity_mapper.actors.frontier_field`) say where to go; the scan says
how far the nearest wall is along each of 80 beams. Neither gives the network
the local geometry as a picture: a door's two jambs and the wall ends beside
them, in the robot's frame, where a passing arc either fits or clips one. The
explorers that generalise feed the network a crop of the map (Chen et al.
2019: an egocentric crop through a conv encoder). This is the coarse version
that an MLP (and ``serve``'s row-wise kernel) takes as it is:

- an ``n`` x ``n`` grid of ``cell`` x ``cell`` metre squares centred on the
  robot, row ``i`` along its heading (back to front), column ``j`` to its
  left (right to left), so the picture turns with the robot;
- each square is sampled at ``sub`` x ``sub`` points on the map (``sub`` =
  ceil(cell / map resolution), so a wall one map cell thick cannot fall
  between two samples): 1 where any sample is solid (hits above
  ``free_threshold`` of visits, the frontier blocks' rule), else -1 where any
  is seen free, else 0 (unknown, or off the map);
- the map is the env's own, integrated at the estimated pose, so the crop is
  computed the same way in training and at test time and nothing extra
  crosses the wire.

:func:`egocentric_crop` is the numba kernel; :func:`egocentric_crop_reference`
its plain-Python twin (the tests hold them equal).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

SOLID, FREE, UNKNOWN = 1.0, -1.0, 0.0


def samples_per_side(cell: float, resolution: float) -> int:
    """Sample points per side of one crop square: at least one per map cell."""
    return max(1, math.ceil(cell / resolution - 1e-9))


@nb.njit(cache=True, nogil=True)
def egocentric_crop(hits, visits, free_threshold, ox, oy, res, rx, ry, theta, cell, sub, out):
    """Fill ``out`` (n x n) with the crop around (rx, ry) facing ``theta``."""
    n = out.shape[0]
    h, w = visits.shape
    c, s = math.cos(theta), math.sin(theta)
    half = 0.5 * (n - 1)
    for i in range(n):
        for j in range(n):
            value = UNKNOWN
            for a in range(sub):
                u = (i - half + (a + 0.5) / sub - 0.5) * cell  # forward
                for b in range(sub):
                    v = (j - half + (b + 0.5) / sub - 0.5) * cell  # left
                    cx = int(math.floor((rx + c * u - s * v - ox) / res))
                    cy = int(math.floor((ry + s * u + c * v - oy) / res))
                    if cx < 0 or cy < 0 or cy >= h or cx >= w:
                        continue
                    seen = visits[cy, cx]
                    if seen <= 0:
                        continue
                    if hits[cy, cx] > free_threshold * seen:
                        value = SOLID
                    elif value == UNKNOWN:
                        value = FREE
            out[i, j] = value


def egocentric_crop_reference(grid, free_threshold, pose, n, cell) -> np.ndarray:
    """Plain twin of :func:`egocentric_crop` on an occupancy grid."""
    res, (ox, oy) = grid.resolution, grid.origin
    hits, visits = np.asarray(grid.hits), np.asarray(grid.visits)
    sub = samples_per_side(cell, res)
    rx, ry, theta = (float(p) for p in pose)
    out = np.zeros((n, n), dtype=np.float32)
    half = (n - 1) / 2
    for i in range(n):
        for j in range(n):
            labels = set()
            for a in range(sub):
                for b in range(sub):
                    u = (i - half + (a + 0.5) / sub - 0.5) * cell
                    v = (j - half + (b + 0.5) / sub - 0.5) * cell
                    wx = rx + math.cos(theta) * u - math.sin(theta) * v
                    wy = ry + math.sin(theta) * u + math.cos(theta) * v
                    cx, cy = math.floor((wx - ox) / res), math.floor((wy - oy) / res)
                    inside = 0 <= cy < visits.shape[0] and 0 <= cx < visits.shape[1]
                    if inside and visits[cy, cx] > 0:
                        solid = hits[cy, cx] > free_threshold * visits[cy, cx]
                        labels.add("solid" if solid else "free")
            out[i, j] = SOLID if "solid" in labels else FREE if "free" in labels else UNKNOWN
    return out


class MapCrop:
    """The crop of one grid at a pose, as the flat vector the observation holds."""

    def __init__(self, n: int, cell: float, free_threshold: float) -> None:
        self.n, self.cell, self.free_threshold = n, cell, free_threshold
        self._out = np.zeros((n, n), dtype=np.float32)

    def __call__(self, grid, pose) -> np.ndarray:
        egocentric_crop(
            grid.hits,
            grid.visits,
            self.free_threshold,
            grid.origin[0],
            grid.origin[1],
            grid.resolution,
            float(pose[0]),
            float(pose[1]),
            float(pose[2]),
            self.cell,
            samples_per_side(self.cell, grid.resolution),
            self._out,
        )
        return self._out.reshape(-1)
