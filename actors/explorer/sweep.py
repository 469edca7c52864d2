"""The chooser's endgame: once no frontier of the planners' size is left,
drive to where a scan would see the map's gaps.

An 80-beam scan leaves single unknown cells between its beams wherever it
sweeps a room from afar: strips of them in a room looked into from its door,
wall faces met at a grazing angle, the corner behind a box seen past its
edge. None is a frontier of 0.5 m (nor a block of the env's 0.2 m
detector), so a frontier explorer that never went near them stops with them
unseen. They were most of the last points of coverage that the planners,
on their longer routes, picked up on the way.

A gap cell is an unknown cell of the SLAM grid with a free 4-neighbour (a
frontier cell at the SLAM grid's own size). A viewpoint is a reachable
planning cell; its gain is the gap area a scan from it would see within
:data:`SWEEP_RANGE`, rays stopped by walls and by unknown cells that are not
gaps (a wall's unseen inside, the outside). Every reachable cell is ranked
first by the gaps within the square inside the range's disc and the path
to it (information gain per metre); down that order, viewpoints at least
:data:`SPREAD_M` apart have their rays cast until :data:`SHORTLIST` would
see enough (or :data:`MAX_CASTS` were cast and one would), and the best
of those wins. The sweep ends when none of :data:`GIVE_UP` would.
"""

from __future__ import annotations

import math

import numpy as np

from curiosity_mapper.actors.explorer.planning import classify_cells
from curiosity_mapper.actors.planners.base import Frontier, frontier_cells
from curiosity_mapper.actors.planners.kernels import visible_unknown

SWEEP_RANGE = 2.0  # m: gaps farther than this are left to a nearer viewpoint
SWEEP_RAYS = 180  # 2 deg: at 2 m the rays lie 7 cm apart
SWEEP_DECAY = 0.2  # the gain per metre's lambda (the rule's decay)
SHORTLIST = 4  # viewpoints that would see enough: the best of them is driven to
MAX_CASTS = 24  # viewpoints whose rays are cast per replan, once one would see enough
GIVE_UP = 400  # ... and while none would (a flat's reachable floor, 0.5 m apart)
SPREAD_M = 0.5  # m between the viewpoints cast from in one replan
REACHED_M = 0.5  # a viewpoint the robot came this near is not chosen again
GAIN_FLOOR = 0.01  # m2, as the chooser's features


def gap_targets(counts, free_threshold: float, occupied_threshold: float):
    """``(gaps, known, walls)`` of a SLAM count grid: the gap cells, the
    known cells and the walls (bool, the grid's shape)."""
    known, free, walls, _ = classify_cells(counts, free_threshold, occupied_threshold)
    return frontier_cells(free, known), known, walls


def box_sums(cells: np.ndarray, f: int, r: int) -> np.ndarray:
    """Per ``f`` x ``f`` block of ``cells`` (bool), how many lie within
    ``r`` blocks of it each way (the square of side ``2 r + 1`` blocks)."""
    return square_sums(block_table(cells, f), r)


def block_table(cells: np.ndarray, f: int) -> np.ndarray:
    """The summed-area table of ``cells`` (bool) counted per ``f`` x ``f``
    block: ``(hb + 1, wb + 1)``, what :func:`square_sums` reads."""
    h, w = cells.shape
    hb, wb = -(-h // f), -(-w // f)
    padded = np.zeros((hb * f, wb * f), np.int64)
    padded[:h, :w] = cells
    blocks = padded.reshape(hb, f, wb, f).sum(axis=(1, 3))
    table = np.zeros((hb + 1, wb + 1), np.int64)
    table[1:, 1:] = blocks.cumsum(0).cumsum(1)
    return table


def square_sums(table: np.ndarray, r: int) -> np.ndarray:
    """Per block of a :func:`block_table`, the count within ``r`` blocks each way."""
    hb, wb = table.shape[0] - 1, table.shape[1] - 1
    y = np.arange(hb)
    x = np.arange(wb)
    y0, y1 = np.clip(y - r, 0, hb), np.clip(y + r + 1, 0, hb)
    x0, x1 = np.clip(x - r, 0, wb), np.clip(x + r + 1, 0, wb)
    return table[y1][:, x1] - table[y0][:, x1] - table[y1][:, x0] + table[y0][:, x0]


def viewpoints(view, slam, cfg, reached, blacklist) -> list[Frontier]:
    """The viewpoints of ``view`` (the chooser's planning map of ``slam``,
    its cells ``cfg.merge`` x the SLAM grid's) that would see at least
    ``cfg.sweep`` m2 of gaps, best first, their cost set (lowest wins); none
    within :data:`REACHED_M` of a point in ``reached`` or 0.5 m of a
    ``blacklist`` goal."""
    gaps, known, walls = gap_targets(slam.counts, cfg.free_threshold, slam.occupied_threshold)
    if not gaps.any():
        return []
    f, res, cell_m2 = cfg.merge, view.resolution, slam.resolution**2
    h, w = view.dist.shape
    # the square round the scan's disc bounds what its rays can see (a cell
    # short of it is not cast from); the square inside the disc, which its
    # rays reach unless a wall is in the way, ranks the rest
    table = block_table(gaps, f)  # once, for both squares
    outer = square_sums(table, int(math.ceil(SWEEP_RANGE / res)))[:h, :w]
    ok = np.isfinite(view.dist) & (outer * cell_m2 >= cfg.sweep)
    box = square_sums(table, int(SWEEP_RANGE / math.sqrt(2) / res))[:h, :w]
    for points, near in ((reached, REACHED_M), (blacklist, 0.5)):
        for px, py in points:
            _clear_disc(ok, view, px, py, near)
    ys, xs = np.nonzero(ok)
    if len(ys) == 0:
        return []
    path = view.dist[ys, xs] * res
    guess = np.log(box[ys, xs] * cell_m2 + GAIN_FLOOR) - SWEEP_DECAY * path
    # rays see the gaps, pass over the known floor, and stop at what is not a gap
    stops, unseen = walls | ~(known | gaps), ~gaps  # once, not per cast
    found, cast = [], 0
    for i in np.argsort(-guess, kind="stable"):
        y, x = int(ys[i]), int(xs[i])
        if not ok[y, x]:  # within SPREAD_M of a cell already cast from
            continue
        xy = view.cell_xy((y, x))
        # the square counts gaps behind walls too: the next cast lies apart
        _clear_disc(ok, view, xy[0], xy[1], SPREAD_M)
        cast += 1
        at = (y * f + f // 2, x * f + f // 2)  # the SLAM cell at the block's centre
        gain = cell_m2 * visible_unknown(
            unseen, stops, at[0], at[1], SWEEP_RAYS, SWEEP_RANGE / slam.resolution
        )
        if gain >= cfg.sweep:
            score = math.log(gain + GAIN_FLOOR) - SWEEP_DECAY * float(path[i])
            found.append(Frontier(0, xy, (y, x), float(path[i]), -score))
        # the box counts gaps behind walls too: with none found yet, go on
        # down the ranking, up to GIVE_UP casts (a handful of ms at the end)
        if len(found) >= SHORTLIST or (found and cast >= MAX_CASTS) or cast >= GIVE_UP:
            break
    found.sort(key=lambda f: f.cost)
    return found


def _clear_disc(ok: np.ndarray, view, px: float, py: float, radius: float) -> None:
    """``ok`` False on the cells whose centres lie within ``radius`` m of (px, py)."""
    res, (ox, oy) = view.resolution, view.grid.origin
    cy, cx, r = (py - oy) / res, (px - ox) / res, radius / res
    y0, y1 = max(int(cy - r), 0), min(int(cy + r) + 2, ok.shape[0])
    x0, x1 = max(int(cx - r), 0), min(int(cx + r) + 2, ok.shape[1])
    if y0 >= y1 or x0 >= x1:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1]
    ok[y0:y1, x0:x1] &= (yy + 0.5 - cy) ** 2 + (xx + 0.5 - cx) ** 2 > r * r
