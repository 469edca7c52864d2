"""Numba kernels of the RBPF, each with a plain-Python twin for the tests.

The scan matcher follows gmapping's: a beam's end point is compared with the
mean hit point of the best cell in a (2k+1)^2 window around it, where a cell
counts when it is occupied (fullness > 0.1) and the cell one step back toward
the sensor is not (gmapping: fullness < 0.1; the two differ only at exactly
0.1). Score = sum exp(-d^2 / sigma); log-likelihood = sum -d^2 / lsigma, with
-0.5 / lsigma for a beam that matched nothing.

Less work per particle than a literal port: the matcher reads one compact
"match field" per map (mean hit point or NaN, kept up to date by the mapping
core for the cells a scan changes) instead of four count arrays; the hill
climber never rescores the pose it just left and gives up a move as soon as
the beams left cannot lift it above the best so far; beam directions come from
precomputed cos/sin by angle addition (two trig calls per pose); and particles
are matched in parallel over both cores.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from curiosity_mapper.common.occupancy import MATCH_FULLNESS, integrate_scan

FULLNESS = MATCH_FULLNESS  # gmapping's m_fullnessThreshold
MAX_ROUNDS = 200  # safety bound on hill-climbing rounds
MAX_KERNEL = 7  # a window row must fit in the 16 bits read after a byte shift


@nb.njit(cache=True, nogil=True, inline="always")
def _row_bits(mask, y, x0, width):
    """Mask bits of cells x0 .. x0 + width - 1 of row y (bit j = cell x0 + j)."""
    byte = x0 >> 3
    word = np.uint32(mask[y, byte]) | (np.uint32(mask[y, byte + 1]) << 8)
    word |= np.uint32(mask[y, byte + 2]) << 16
    return (word >> (x0 & 7)) & ((1 << width) - 1)


@nb.njit(cache=True, nogil=True, inline="always")
def _window_best(field, mask, ex, ey, ix, iy, fx, fy, kernel):
    """Smallest squared distance from (ex, ey) to a matchable mean hit point
    in the window; 1e300 when none. Caller guarantees the window is inside.

    A window cell matches when its mask bit is set and the bit of the cell one
    step back toward the sensor is not: three rows of bit operations decide
    that without a branch per cell; only matching cells read the field."""
    best = 1e300
    width = 2 * kernel + 1
    for wy in range(-kernel, kernel + 1):
        cy = iy + wy
        ok = _row_bits(mask, cy, ix - kernel, width) & ~_row_bits(mask, fy + wy, fx - kernel, width)
        while ok:
            j = 0
            while not (ok >> j) & 1:
                j += 1
            ok &= ok - 1  # clear the lowest set bit
            cx = ix - kernel + j
            mx = field[cy, cx, 0] - ex
            my = field[cy, cx, 1] - ey
            d2 = mx * mx + my * my
            if d2 < best:
                best = d2
    return best


def scan_geometry(ranges, cos_off, sin_off, usable, res):
    """The scan in the robot frame, once per update for every particle and pose:
    per usable beam its end point in cells (r cos, r sin) / res and its unit
    direction (for the cell one step back toward the sensor)."""
    keep = (ranges > 0.0) & (ranges < usable)
    r = ranges[keep]
    return np.ascontiguousarray(
        np.stack(
            [r * cos_off[keep] / res, r * sin_off[keep] / res, cos_off[keep], sin_off[keep]], axis=1
        )
    )


@nb.njit(cache=True, nogil=True, fastmath=True)
def score_pose(field, mask, ox, oy, res, px, py, pth, beams, sigma, lsigma, kernel, bound=-1.0):
    """(score, log-likelihood) of a scan at pose (px, py, pth) on one map.

    ``beams`` comes from :func:`scan_geometry`. ``field`` is the map's match
    field (mean hit point where fullness > 0.1, NaN elsewhere) and ``mask`` the
    same flag as bits, both kept by the mapping core.

    With ``bound`` >= 0 the caller only wants to know whether the score beats
    it: a beam adds at most 1, so once the score plus the beams left cannot
    exceed ``bound`` the pose is given up and (-inf, -inf) returned."""
    rows, cols = field.shape[0], field.shape[1]
    c = math.cos(pth)
    s = math.sin(pth)
    gpx = (px - ox) / res
    gpy = (py - oy) / res
    score = 0.0
    like = 0.0
    no_hit = -0.5 / lsigma
    edge = kernel + 1.0
    left = float(beams.shape[0])
    for b in range(beams.shape[0]):
        left -= 1.0
        lx, ly, ux, uy = beams[b, 0], beams[b, 1], beams[b, 2], beams[b, 3]
        gx = gpx + c * lx - s * ly
        gy = gpy + s * lx + c * ly
        # Windows around the end cell and the cell behind it (one cell back)
        # must lie inside the map; beams ending nearer the border match nothing.
        if not (edge <= gx < cols - edge and edge <= gy < rows - edge):
            like += no_hit
            continue
        ix = int(gx)  # gx > 0 here, so truncation is floor
        iy = int(gy)
        fx = int(gx - (c * ux - s * uy))  # one cell back toward the sensor
        fy = int(gy - (s * ux + c * uy))
        best = _window_best(field, mask, ox + gx * res, oy + gy * res, ix, iy, fx, fy, kernel)
        if best < 1e300:
            score += math.exp(-best / sigma)
            like += -best / lsigma
        else:
            like += no_hit
        if score + left <= bound:
            return -math.inf, -math.inf
    return score, like


@nb.njit(cache=True, nogil=True)
def hill_climb(
    field,
    mask,
    ox,
    oy,
    res,
    pose,
    beams,
    sigma,
    lsigma,
    kernel,
    lstep,
    astep,
    iterations,
    out,
):
    """gmapping's optimiser: try +-lstep in x and y and +-astep in theta, keep
    the best improvement; without one, halve both steps; stop after
    ``iterations`` halvings. Writes the pose to ``out``; returns (score,
    log-likelihood at the result, log-likelihood at the start, evals).

    Two savings that leave the result unchanged: the move that undoes the last
    step is skipped (its pose was just scored and lost), and a move is given up
    part-way through the beams once it can no longer beat the round's best
    (on env2 this makes matching 1.4x faster on one core)."""
    x, y, th = pose[0], pose[1], pose[2]
    best, best_like = score_pose(field, mask, ox, oy, res, x, y, th, beams, sigma, lsigma, kernel)
    start_like = best_like
    evals = 1
    ls, ang = lstep, astep
    refinements = 0
    rounds = 0
    came_from = -1
    while refinements < iterations and rounds < MAX_ROUNDS:
        rounds += 1
        round_best, round_like = best, best_like
        bx, by, bth = x, y, th
        best_move = -1
        for move in range(6):
            if move == came_from:
                continue
            cx, cy, cth = x, y, th
            if move == 0:
                cx += ls
            elif move == 1:
                cx -= ls
            elif move == 2:
                cy += ls
            elif move == 3:
                cy -= ls
            elif move == 4:
                cth += ang
            else:
                cth -= ang
            sc, lk = score_pose(
                field, mask, ox, oy, res, cx, cy, cth, beams, sigma, lsigma, kernel, round_best
            )
            evals += 1
            if sc > round_best:
                round_best, round_like = sc, lk
                bx, by, bth = cx, cy, cth
                best_move = move
        if round_best > best:
            best, best_like = round_best, round_like
            x, y, th = bx, by, bth
            came_from = best_move ^ 1  # moves come in +/- pairs: 0/1, 2/3, 4/5
        else:
            came_from = -1
            ls *= 0.5
            ang *= 0.5
            refinements += 1
    out[0] = x
    out[1] = y
    out[2] = math.atan2(math.sin(th), math.cos(th))
    return best, best_like, start_like, evals


@nb.njit(cache=True, nogil=True, parallel=True)
def match_particles(
    field,
    mask,
    ox,
    oy,
    res,
    poses,
    beams,
    sigma,
    lsigma,
    kernel,
    lstep,
    astep,
    iterations,
    minimum_score,
    log_weights,
    accumulated,
    evals_out,
):
    """Scan-match every particle on its own map (in parallel); the particle
    moves to the match when its score beats ``minimum_score``, and its weight
    gains the log-likelihood at the pose it ends on."""
    n = poses.shape[0]
    for i in nb.prange(n):
        out = np.empty(3)
        score, like, start_like, evals = hill_climb(
            field[i],
            mask[i],
            ox,
            oy,
            res,
            poses[i],
            beams,
            sigma,
            lsigma,
            kernel,
            lstep,
            astep,
            iterations,
            out,
        )
        if score > minimum_score:
            poses[i, 0] = out[0]
            poses[i, 1] = out[1]
            poses[i, 2] = out[2]
        else:
            like = start_like  # the particle keeps its odometry sample
        log_weights[i] += like
        accumulated[i] += like
        evals_out[i] = evals


@nb.njit(cache=True, nogil=True, parallel=True)
def integrate_particles(
    counts,
    sums,
    field,
    mask,
    footprint,
    stats,
    ox,
    oy,
    res,
    poses,
    ranges,
    offsets,
    max_range,
    usable,
):
    """The known-pose mapping core (:func:`integrate_scan`), once per particle on
    its own map (parallel)."""
    for i in nb.prange(poses.shape[0]):
        integrate_scan(
            counts[i],
            sums[i],
            footprint,
            field[i],
            mask[i],
            stats[i],
            ox,
            oy,
            res,
            poses[i, 0],
            poses[i, 1],
            poses[i, 2],
            ranges,
            offsets,
            max_range,
            usable,
        )


@nb.njit(cache=True, nogil=True, parallel=True)
def copy_particles(counts, sums, field, mask, stats, src, dst):
    """maps[dst[j]] <- maps[src[j]] for each j (the slots resampling freed)."""
    for j in nb.prange(src.shape[0]):
        s, d = src[j], dst[j]
        counts[d] = counts[s]
        sums[d] = sums[s]
        field[d] = field[s]
        mask[d] = mask[s]
        stats[d] = stats[s]


def systematic_resample(weights: np.ndarray, u: float) -> np.ndarray:
    """Low-variance resampling: N evenly spaced pointers offset by u in [0, 1)."""
    n = len(weights)
    cumulative = np.cumsum(weights / weights.sum())
    cumulative[-1] = 1.0
    return np.searchsorted(cumulative, (u + np.arange(n)) / n, side="right").astype(np.int64)


def plan_copies(indices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Turn resampled ``indices`` into the fewest map copies.

    A particle drawn at least once keeps its slot (its map stays in place);
    each extra draw is copied into a slot of a particle that was not drawn.
    Returns (new_order, src, dst): after copying, slot k holds particle
    new_order[k], and only len(src) = N - distinct maps were copied.
    """
    n = len(indices)
    counts = np.bincount(indices, minlength=n)
    free = [k for k in range(n) if counts[k] == 0]
    order = np.arange(n)
    src, dst = [], []
    for j in np.flatnonzero(counts > 1):
        for _ in range(counts[j] - 1):
            k = free.pop()
            src.append(j)
            dst.append(k)
            order[k] = j
    return order, np.array(src, dtype=np.int64), np.array(dst, dtype=np.int64)


# -- plain-Python twins (tests) ----------------------------------------------------


def score_pose_reference(
    grid_arrays, origin, res, pose, ranges, offsets, usable, sigma, lsigma, kernel=1
):
    """Twin of :func:`score_pose`, written from gmapping's description."""
    hits, visits, sum_x, sum_y = grid_arrays
    rows, cols = hits.shape
    ox, oy = origin
    px, py, pth = pose
    score = like = 0.0

    def fullness(cy, cx):
        return hits[cy, cx] / visits[cy, cx] if visits[cy, cx] else -1.0

    # A cell matches when fullness > 0.1 and the cell before it does not.
    for r, off in zip(ranges, offsets, strict=True):
        if not r > 0 or r >= usable:
            continue
        a = pth + off
        ex, ey = px + r * math.cos(a), py + r * math.sin(a)
        fx_, fy_ = ex - res * math.cos(a), ey - res * math.sin(a)
        gx, gy = (ex - ox) / res, (ey - oy) / res
        if not (kernel + 1 <= gx < cols - kernel - 1 and kernel + 1 <= gy < rows - kernel - 1):
            like += -0.5 / lsigma  # too near the map's border to match
            continue
        ix, iy = math.floor(gx), math.floor(gy)
        fx, fy = math.floor((fx_ - ox) / res), math.floor((fy_ - oy) / res)
        candidates = []
        for wy in range(-kernel, kernel + 1):
            for wx in range(-kernel, kernel + 1):
                cy, cx, qy, qx = iy + wy, ix + wx, fy + wy, fx + wx
                if not (0 <= cy < rows and 0 <= cx < cols and 0 <= qy < rows and 0 <= qx < cols):
                    continue
                if fullness(cy, cx) > FULLNESS and not fullness(qy, qx) > FULLNESS:
                    mx = sum_x[cy, cx] / hits[cy, cx] - ex
                    my = sum_y[cy, cx] / hits[cy, cx] - ey
                    candidates.append(mx * mx + my * my)
        if candidates:
            score += math.exp(-min(candidates) / sigma)
            like += -min(candidates) / lsigma
        else:
            like += -0.5 / lsigma
    return score, like


def hill_climb_reference(score_fn, pose, lstep, astep, iterations):
    """Twin of :func:`hill_climb` over any ``score_fn(pose) -> float``."""
    x, y, th = pose
    best = score_fn((x, y, th))
    evals = 1
    while iterations > 0:
        moves = [
            (x + lstep, y, th),
            (x - lstep, y, th),
            (x, y + lstep, th),
            (x, y - lstep, th),
            (x, y, th + astep),
            (x, y, th - astep),
        ]
        scores = [score_fn(m) for m in moves]
        evals += 6
        k = int(np.argmax(scores))
        if scores[k] > best:
            best, (x, y, th) = scores[k], moves[k]
        else:
            lstep, astep, iterations = lstep / 2, astep / 2, iterations - 1
    return (x, y, math.atan2(math.sin(th), math.cos(th))), best, evals
