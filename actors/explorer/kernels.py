"""The explorer's numba kernel: every frontier cluster's size, centroid and
goal in two passes over the grid, where
:meth:`~curiosity_mapper.actors.planners.base.FrontierPlanner.candidates`
(its plain twin) scans the whole grid once per cluster: 45 of a replan's
54 ms on flat:1003, with ~230 clusters (most of them specks below the size
limit) per replan.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def cluster_goals(labels, count, dist, ox, oy, res):
    """Per cluster k of ``labels`` (0..count-1): cells, sum of x, sum of y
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
