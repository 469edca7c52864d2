"""2D LiDAR ray casting on an occupancy grid.

:func:`cast_scan` is the numba kernel the simulator uses: an exact grid
traversal (Amanatides & Woo) per beam. :func:`cast_ray_reference` is its
plain-Python twin for the tests: a brute-force slab intersection against every
solid cell, slow but obviously right.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def cast_ray(solid, ox, oy, res, x, y, angle, max_range):
    """Distance from (x, y) along ``angle`` to the first solid cell, capped at
    ``max_range``; 0 when the origin is already inside a solid cell. Leaving
    the grid counts as a hit at the border (maps are closed)."""
    rows, cols = solid.shape
    gx = (x - ox) / res
    gy = (y - oy) / res
    ix = int(math.floor(gx))
    iy = int(math.floor(gy))
    if ix < 0 or iy < 0 or ix >= cols or iy >= rows or solid[iy, ix]:
        return 0.0
    dx = math.cos(angle)
    dy = math.sin(angle)
    max_t = max_range / res
    if dx > 0.0:
        step_x = 1
        t_dx = 1.0 / dx
        t_x = (ix + 1 - gx) * t_dx
    elif dx < 0.0:
        step_x = -1
        t_dx = -1.0 / dx
        t_x = (gx - ix) * t_dx
    else:
        step_x = 0
        t_dx = math.inf
        t_x = math.inf
    if dy > 0.0:
        step_y = 1
        t_dy = 1.0 / dy
        t_y = (iy + 1 - gy) * t_dy
    elif dy < 0.0:
        step_y = -1
        t_dy = -1.0 / dy
        t_y = (gy - iy) * t_dy
    else:
        step_y = 0
        t_dy = math.inf
        t_y = math.inf
    while True:
        if t_x < t_y:
            t = t_x
            ix += step_x
            t_x += t_dx
        else:
            t = t_y
            iy += step_y
            t_y += t_dy
        if t >= max_t:
            return max_range
        if ix < 0 or iy < 0 or ix >= cols or iy >= rows or solid[iy, ix]:
            return t * res


@nb.njit(cache=True, nogil=True)
def cast_scan(solid, ox, oy, res, x, y, theta, offsets, max_range, out):
    """Fill ``out[i]`` with the true range of beam ``theta + offsets[i]``."""
    for i in range(offsets.shape[0]):
        out[i] = cast_ray(solid, ox, oy, res, x, y, theta + offsets[i], max_range)


def beam_offsets(beams: int) -> np.ndarray:
    """Beam angles relative to the heading, evenly over 360 deg, beam 0 straight ahead."""
    return np.arange(beams, dtype=np.float64) * (2.0 * np.pi / beams)


def cast_ray_reference(
    solid: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    x: float,
    y: float,
    angle: float,
    max_range: float,
) -> float:
    """Plain-Python twin of :func:`cast_ray`: the nearest entry of the ray into
    any solid cell (or the grid border), by slab intersection with each cell."""
    rows, cols = solid.shape
    ix, iy = math.floor((x - ox) / res), math.floor((y - oy) / res)
    if not (0 <= ix < cols and 0 <= iy < rows) or solid[iy, ix]:
        return 0.0
    dx, dy = math.cos(angle), math.sin(angle)

    def entry(x0: float, x1: float, y0: float, y1: float) -> float:
        t_lo, t_hi = 0.0, math.inf
        for p, d, lo, hi in ((x, dx, x0, x1), (y, dy, y0, y1)):
            if abs(d) < 1e-15:
                if not lo <= p <= hi:
                    return math.inf
                continue
            a, b = (lo - p) / d, (hi - p) / d
            t_lo, t_hi = max(t_lo, min(a, b)), min(t_hi, max(a, b))
        return t_lo if t_lo <= t_hi else math.inf

    best = math.inf
    for cy in range(rows):
        for cx in range(cols):
            if solid[cy, cx]:
                best = min(
                    best,
                    entry(ox + cx * res, ox + (cx + 1) * res, oy + cy * res, oy + (cy + 1) * res),
                )
    # The border of the grid behaves as a wall.
    xmin, xmax, ymin, ymax = ox, ox + cols * res, oy, oy + rows * res
    for t in (
        (xmax - x) / dx if dx > 1e-15 else math.inf,
        (xmin - x) / dx if dx < -1e-15 else math.inf,
        (ymax - y) / dy if dy > 1e-15 else math.inf,
        (ymin - y) / dy if dy < -1e-15 else math.inf,
    ):
        best = min(best, t)
    return min(best, max_range)
