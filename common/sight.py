"""Line of sight on a solid grid, from cell centres (the oracle's sensor model).

A point is seen from the centre of a cell ``a`` when the straight segment
between them enters no solid cell before the point's own cell (a wall is seen,
what lies behind it is not). A segment that passes exactly through a grid
corner slips between the two cells beside that corner unless both are solid: a
wall of diagonally touching cells stays closed, while a single corner does not
hide what a ray a hair to its side would reach.

A free cell is seen when its centre is. A solid cell is seen when its centre
or a point inset ``INSET / SUB`` of a cell from one of its corners is, so that
a wall met at a grazing angle counts as the LiDAR's ray that enters it through
its face does (its centre alone would need 45 degrees of incidence).

:func:`sees` and :func:`seen_targets` are numba kernels (an integer grid walk,
exact: no floating point decides a step); :func:`sees_reference` is the
plain-Python twin, a brute-force test of the segment against every cell in its
box with exact fractions.
"""

from __future__ import annotations

from fractions import Fraction

import numba as nb
import numpy as np

DIRECTION_BINS = 1024  # directions a viewpoint remembers a hiding wall cell for
SUB = 20  # end points are placed in twentieths of a cell
INSET = 9  # a solid cell's corner points, 9/20 of a cell from its centre per axis
CORNERS = ((INSET, INSET), (INSET, -INSET), (-INSET, INSET), (-INSET, -INSET))


@nb.njit(cache=True, nogil=True)
def _walk(solid, ay, ax, by, bx, ey, ex):
    """The grid walk behind :func:`sees`, from the centre of (ay, ax) to the
    point (ey, ex) / SUB off the centre of (by, bx): -1 when the point is seen,
    else the flat index ``y * cols + x`` of the solid cell that hides it (-2
    when two solid cells meeting at a corner do)."""
    big_dx = SUB * (bx - ax) + ex
    big_dy = SUB * (by - ay) + ey
    sx = 1 if big_dx > 0 else -1
    sy = 1 if big_dy > 0 else -1
    adx, ady = abs(big_dx), abs(big_dy)
    nx, ny = abs(bx - ax), abs(by - ay)
    half = SUB // 2
    # The k-th vertical grid line is crossed at t = (SUB k + half) / adx, the
    # m-th horizontal one at (SUB m + half) / ady: compare in integers.
    k = 0
    m = 0
    x, y = ax, ay
    never = 1 << 62
    while k < nx or m < ny:
        tx = (SUB * k + half) * ady if k < nx else never
        ty = (SUB * m + half) * adx if m < ny else never
        if tx < ty:
            x += sx
            k += 1
        elif ty < tx:
            y += sy
            m += 1
        else:  # through a corner: closed only when both cells beside it are solid
            if solid[y, x + sx] and solid[y + sy, x]:
                return -2
            x += sx
            y += sy
            k += 1
            m += 1
        if x == bx and y == by:
            return -1
        if solid[y, x]:
            return y * solid.shape[1] + x
    return -1


@nb.njit(cache=True, nogil=True)
def sees(solid, ay, ax, by, bx):
    """True when cell (by, bx) is seen from the centre of (ay, ax), as the
    module says (its centre; for a solid cell, also its corner points)."""
    if _walk(solid, ay, ax, by, bx, 0, 0) == -1:
        return True
    if solid[by, bx]:
        for ey, ex in CORNERS:
            if _walk(solid, ay, ax, by, bx, ey, ex) == -1:
                return True
    return False


@nb.njit(cache=True, nogil=True, inline="always")
def _slab(a, b, e, c):
    """The segment's parameter interval (lo / d, hi / d) inside the slab of
    cell c along one axis, scaled by SUB; (lo, hi, d)."""
    big_d = SUB * (b - a) + e
    half = SUB // 2
    if big_d == 0:
        return (-1, 2, 1) if c == a else (1, 0, 1)
    s = SUB * (c - a) if big_d > 0 else -SUB * (c - a)
    return s - half, s + half, abs(big_d)


@nb.njit(cache=True, nogil=True, inline="always")
def _crosses(ay, ax, by, bx, ey, ex, cy, cx):
    """Does the segment from the centre of a to the point (ey, ex) / SUB off
    the centre of b enter the open square of cell c? Every lower end of the
    per-axis intervals must lie below every upper one (and within [0, 1])."""
    xlo, xhi, xd = _slab(ax, bx, ex, cx)
    ylo, yhi, yd = _slab(ay, by, ey, cy)
    return (
        xlo < xhi
        and ylo < yhi
        and xlo < xd
        and ylo < yd
        and xhi > 0
        and yhi > 0
        and xlo * yd < yhi * xd
        and ylo * xd < xhi * yd
    )


@nb.njit(cache=True, nogil=True, inline="always")
def _angle_bin(dy, dx, bins):
    """Bin of the direction (dy, dx) by its diamond angle (monotone in the
    angle, in [0, 4), no trigonometry)."""
    if dy >= 0:
        p = dy / (dx + dy) if dx >= 0 else 1.0 - dx / (dy - dx)
    else:
        p = 2.0 - dy / (-dx - dy) if dx < 0 else 3.0 + dx / (dx - dy)
    return min(int(p * (bins / 4.0)), bins - 1)


@nb.njit(cache=True, nogil=True, inline="always")
def _nearer(vy, vx, c, old, cols):
    """Is solid cell c nearer (vy, vx) than cell ``old`` (or is there none)?"""
    if old < 0:
        return True
    d_new = (c // cols - vy) ** 2 + (c % cols - vx) ** 2
    return d_new < (old // cols - vy) ** 2 + (old % cols - vx) ** 2


@nb.njit(cache=True, nogil=True)
def look(solid, vy, vx, ty, tx, idx, count, max_cells, blockers, hiders, flags):
    """``flags[k] = 1`` when target ``idx[k]`` (k < count) is within
    ``max_cells`` of (vy, vx), centre to centre, and seen from it; else 0.

    The same answers as :func:`sees`, faster: a segment through a solid cell's
    interior is hidden whatever else it crosses, so each point of a target is
    first tested against solid cells that hid something before: ``hiders[t]``
    (per target, kept from one viewpoint to the next; -1 for none) and
    ``blockers`` (per direction bin from this viewpoint, the nearest cell found
    hiding a target there; reset here). Only a point none of them hides is
    walked."""
    cols = solid.shape[1]
    nb_ = blockers.shape[0]
    blockers[:] = -1
    r2 = max_cells * max_cells
    cands = np.empty(4, np.int64)
    for k in range(count):
        t = idx[k]
        y, x = ty[t], tx[t]
        dy, dx = y - vy, x - vx
        flags[k] = 0
        if dx * dx + dy * dy > r2:
            continue
        if dx == 0 and dy == 0:
            flags[k] = 1
            continue
        c = hiders[t]
        if not solid[y, x]:  # a free cell: its centre only
            if c >= 0 and _crosses(vy, vx, y, x, 0, 0, c // cols, c % cols):
                continue
            b = _angle_bin(dy, dx, nb_)
            hidden = False
            for j in (b - 1, b, b + 1):
                c = blockers[j % nb_]
                if c >= 0 and _crosses(vy, vx, y, x, 0, 0, c // cols, c % cols):
                    hiders[t] = c
                    hidden = True
                    break
            if hidden:
                continue
            c = _walk(solid, vy, vx, y, x, 0, 0)
            if c == -1:
                flags[k] = 1
            elif c >= 0:
                hiders[t] = c
                if _nearer(vy, vx, c, blockers[b], cols):
                    blockers[b] = c
            continue
        # A wall cell: its centre and corner points, each hidden by any
        # candidate or walked.
        b = _angle_bin(dy, dx, nb_)
        cands[0] = c
        cands[1] = blockers[(b - 1) % nb_]
        cands[2] = blockers[b]
        cands[3] = blockers[(b + 1) % nb_]
        for p in range(5):
            ey, ex = (0, 0) if p == 0 else CORNERS[p - 1]
            hidden = False
            for c in cands:
                if (
                    c >= 0
                    and c != y * cols + x
                    and _crosses(vy, vx, y, x, ey, ex, c // cols, c % cols)
                ):
                    hidden = True
                    break
            if hidden:
                continue
            c = _walk(solid, vy, vx, y, x, ey, ex)
            if c == -1:
                flags[k] = 1
                break
            if c >= 0:
                hiders[t] = c
                cands[0] = c
                if _nearer(vy, vx, c, blockers[b], cols):
                    blockers[b] = c


@nb.njit(cache=True, nogil=True)
def seen_targets(solid, vy, vx, ty, tx, max_cells, out):
    """``out[i] = 1`` when target (ty[i], tx[i]) lies within ``max_cells`` cell
    lengths of (vy, vx), centre to centre, and is seen from it; else 0."""
    blockers = np.empty(DIRECTION_BINS, np.int64)
    hiders = np.full(ty.shape[0], -1, np.int64)
    look(
        solid, vy, vx, ty, tx, np.arange(ty.shape[0]), ty.shape[0], max_cells, blockers, hiders, out
    )


def _crosses_interior(a, b, cy, cx) -> bool:
    """Does the segment from point a to point b, (y, x) in cell units with
    cell centres at integers, enter the open square of cell (cy, cx)?"""
    lo, hi = Fraction(0), Fraction(1)
    for p, q, c in ((a[1], b[1], cx), (a[0], b[0], cy)):
        d = q - p
        if d == 0:
            if not abs(p - c) < Fraction(1, 2):
                return False
            continue
        t0, t1 = (c - p - Fraction(1, 2)) / d, (c - p + Fraction(1, 2)) / d
        lo, hi = max(lo, min(t0, t1)), min(hi, max(t0, t1))
    return lo < hi


def _sees_point_reference(solid, ay, ax, by, bx, ey, ex) -> bool:
    """Is the point (ey, ex) / SUB off the centre of cell b seen from the
    centre of cell a? Brute force over the cells and corners of the box."""
    a, b = (Fraction(ay), Fraction(ax)), (by + Fraction(ey, SUB), bx + Fraction(ex, SUB))
    y0, y1 = sorted((ay, by))
    x0, x1 = sorted((ax, bx))
    for cy in range(y0, y1 + 1):
        for cx in range(x0, x1 + 1):
            if (cy, cx) in ((ay, ax), (by, bx)) or not solid[cy, cx]:
                continue
            if _crosses_interior(a, b, cy, cx):
                return False
    dy, dx = b[0] - a[0], b[1] - a[1]
    # Corners sit at half-integers: (cx + 1/2, cy + 1/2) for cell (cy, cx).
    for cy in range(y0, y1):
        for cx in range(x0, x1):
            py, px = Fraction(2 * cy + 1, 2), Fraction(2 * cx + 1, 2)
            if (px - a[1]) * dy != (py - a[0]) * dx:
                continue  # the corner is off the line
            beside = [(cy, cx), (cy, cx + 1), (cy + 1, cx), (cy + 1, cx + 1)]
            beside = [c for c in beside if not _crosses_interior(a, b, *c)]
            if len(beside) == 2 and all(solid[c] for c in beside):
                return False
    return True


def sees_reference(solid: np.ndarray, ay: int, ax: int, by: int, bx: int) -> bool:
    """Plain twin of :func:`sees`: every cell in the segment's box is tested
    for an interior crossing, every grid corner for lying on the segment."""
    points = [(0, 0)] + (list(CORNERS) if solid[by, bx] else [])
    return any(_sees_point_reference(solid, ay, ax, by, bx, ey, ex) for ey, ex in points)


@nb.njit(cache=True, nogil=True)
def sight_matrix(solid, vy, vx, ty, tx, max_cells):
    """``M[j, i] = 1`` when viewpoint j sees target i within range (uint8)."""
    out = np.zeros((vy.shape[0], ty.shape[0]), dtype=np.uint8)
    idx = np.arange(ty.shape[0])
    blockers = np.empty(DIRECTION_BINS, np.int64)
    hiders = np.full(ty.shape[0], -1, np.int64)
    for j in range(vy.shape[0]):
        look(solid, vy[j], vx[j], ty, tx, idx, ty.shape[0], max_cells, blockers, hiders, out[j])
    return out


@nb.njit(cache=True, nogil=True)
def _morton(y, x):
    """Z-order key of a cell: neighbours in space are mostly neighbours in key."""
    key = 0
    for bit in range(16):
        key |= ((x >> bit) & 1) << (2 * bit) | ((y >> bit) & 1) << (2 * bit + 1)
    return key


@nb.njit(cache=True, nogil=True)
def _sweep_band(solid, vy, vx, order, ty, tx, max_cells, need, state):
    """Visit viewpoints ``order``; ``state`` = (unseen, flags, blockers, hiders,
    counts) where counts = [left, seen]. Returns the position in ``order`` at
    which ``need`` is reached, or -1."""
    unseen, flags, blockers, hiders, counts = state
    for p in range(order.shape[0]):
        j = order[p]
        left = counts[0]
        look(solid, vy[j], vx[j], ty, tx, unseen, left, max_cells, blockers, hiders, flags)
        kept = 0
        for i in range(left):
            if flags[i]:
                counts[1] += 1
            else:
                unseen[kept] = unseen[i]
                kept += 1
        counts[0] = kept
        if counts[1] >= need:
            return p
    return -1


@nb.njit(cache=True, nogil=True)
def first_sight_sweep(solid, vy, vx, ty, tx, max_cells, need, band):
    """Visit the viewpoints in the order given; return the index of the first
    one at which at least ``need`` targets have been seen (-1 if never), and
    how many were seen by then.

    Each target is tested only until it is seen. For speed the viewpoints go
    in bands of ``band``, each visited in Z-order (neighbours one after the
    other, so the cell that hid a target from one viewpoint mostly hides it
    from the next); the band in which ``need`` is reached is visited again,
    from the state before it, in the given order, so the answer is the same
    as a visit in the given order."""
    n = vy.shape[0]
    unseen = np.arange(ty.shape[0])
    state = (
        unseen,
        np.zeros(ty.shape[0], dtype=np.uint8),
        np.empty(DIRECTION_BINS, np.int64),
        np.full(ty.shape[0], -1, np.int64),
        np.array([ty.shape[0], 0]),
    )
    for a in range(0, n, band):
        b = min(a + band, n)
        keys = np.empty(b - a, np.int64)
        for j in range(a, b):
            keys[j - a] = _morton(vy[j], vx[j])
        before = (unseen.copy(), state[4].copy())
        if _sweep_band(solid, vy, vx, a + np.argsort(keys), ty, tx, max_cells, need, state) >= 0:
            unseen[:] = before[0]
            state[4][:] = before[1]
            p = _sweep_band(solid, vy, vx, np.arange(a, b), ty, tx, max_cells, need, state)
            return a + p, state[4][1]
    return -1, state[4][1]


def first_sight_sweep_reference(solid, vy, vx, ty, tx, max_cells, need, band=None):
    """Plain twin of :func:`first_sight_sweep`: in the given order, every pair
    tested with the twin of :func:`sees` (``band`` is a speed setting only)."""
    seen = np.zeros(len(ty), dtype=bool)
    for j in range(len(vy)):
        for i in range(len(ty)):
            near = (ty[i] - vy[j]) ** 2 + (tx[i] - vx[j]) ** 2 <= max_cells * max_cells
            if not seen[i] and near:
                seen[i] = sees_reference(solid, int(vy[j]), int(vx[j]), int(ty[i]), int(tx[i]))
        if seen.sum() >= need:
            return j, int(seen.sum())
    return -1, int(seen.sum())
