"""A gmapping-style Rao-Blackwellized particle filter.

Per odometry reading every particle is moved by a sample of the motion model.
Once the accumulated motion passes the linear or angular threshold the scan is
processed: each particle is scan-matched on its own map (hill climbing from its
sample), weighted by the scan's log-likelihood, the set is resampled
(systematic) when Neff < threshold * N, and the scan is added to every
particle's map at its pose. The estimate is the particle with the largest
accumulated log-likelihood.

No ground truth enters: the filter knows the initial pose (it defines the map
frame), the map's bounds and cell size (gmapping's xmin/xmax/ymin/ymax/delta)
and the number of cells a complete map has (for completeness).

Maps are dense per particle, (N, H, W) arrays. Resampling copies without waste:
a particle drawn at least once keeps its slot and its map stays where it is;
only the extra draws are copied, into the slots of particles that were not
drawn, in parallel. That is N - (distinct survivors) copies and no allocation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.occupancy import ENTROPY, KNOWN, CellViews, OccupancyGrid, mask_shape
from curiosity_mapper.common.raycast import beam_offsets
from curiosity_mapper.common.robot import motion_std, relative_motion
from curiosity_mapper.slam_service.kernels import (
    copy_particles,
    integrate_particles,
    match_particles,
    plan_copies,
    scan_geometry,
    systematic_resample,
)


@dataclass
class RbpfConfig:
    """gmapping's parameters; particles and update thresholds from the paper."""

    particles: int = param(80, "number of particles (paper: 80)")
    linear_update: float = param(0.05, "process a scan after this much translation, m")
    angular_update: float = param(0.05, "... or this much rotation, rad")
    srr: float = param(0.1, "motion model: translation error per metre")
    srt: float = param(0.2, "motion model: rotation error per metre")
    str: float = param(0.1, "motion model: translation error per radian")
    stt: float = param(0.2, "motion model: rotation error per radian")
    sigma: float = param(0.05, "scan-matcher score kernel, m^2")
    kernel_size: int = param(1, "half-width of the matching window, cells")
    lstep: float = param(0.05, "initial linear step of the hill climber, m")
    astep: float = param(0.05, "initial angular step of the hill climber, rad")
    iterations: int = param(5, "step halvings before the hill climber stops")
    lsigma: float = param(0.075, "likelihood kernel, m^2")
    # gmapping's ogain is 3, made for scans of hundreds of beams: it divides the
    # log-likelihood by 3 N before the weights. With 80 beams the log-likelihood
    # differences are ~10x smaller and weights at ogain 3 stay nearly uniform
    # (Neff ~ 0.9 N): particles 1-2 m off survive, their smeared maps score
    # well, and in a recorded training episode the best particle jumped 1.7 m.
    # At 1.0 the replay stays within 0.15 m (tests/test_slam.py) with ~27
    # resamplings in 500 updates; 0.3 also works but resamples ~100 times, and
    # the map copies cost 10 % of the one-core speed.
    ogain: float = param(1.0, "weight smoothing gain (gmapping: 3 for dense scans)")
    minimum_score: float = param(0.0, "a match below this keeps the odometry sample")
    resample_threshold: float = param(0.5, "resample when Neff < this * particles")
    occupied_threshold: float = param(0.6, "occupancy above which a cell is a wall (paper: 0.6)")
    max_range: float = param(10.0, "LiDAR maximum range, m")
    usable_range: float = param(10.0, "beams are used up to this range, m")
    beams: int = param(80, "beams over 360 deg")

    def __post_init__(self) -> None:
        if self.particles < 1 or self.iterations < 0 or not 0 <= self.kernel_size <= 7:
            raise ConfigError(f"rbpf: bad particles/iterations/kernel_size in {self}")
        if min(self.sigma, self.lsigma, self.ogain, self.lstep, self.astep) <= 0:
            raise ConfigError(f"rbpf: sigma, lsigma, ogain, lstep, astep must be > 0 in {self}")


@dataclass
class MapSpec:
    """The grid a session maps into (bounds + cell size) and how many cells a
    complete map has. The map frame is the frame of the initial pose."""

    shape: tuple[int, int]
    resolution: float
    origin: tuple[float, float]
    complete_cells: int


@dataclass
class SlamUpdate:
    pose: np.ndarray
    completeness: float
    entropy: float
    neff: float
    processed: bool
    resampled: bool
    seconds: float
    evaluations: int = 0


class RBPF(CellViews):
    """One filter = one mapping session (one actor episode)."""

    def __init__(self, cfg: RbpfConfig, spec: MapSpec, seed: int = 0) -> None:
        self.cfg, self.spec = cfg, spec
        n, (h, w) = cfg.particles, spec.shape
        if h * w * n > 400_000_000:
            raise ConfigError(f"rbpf: {n} maps of {h}x{w} cells do not fit in memory")
        self.counts = np.zeros((n, h, w, 2), dtype=np.int32)  # hits, visits
        self.sums = np.zeros((n, h, w, 2), dtype=np.float64)  # sum of hit points
        self.field = np.full((n, h, w, 2), np.nan, dtype=np.float32)
        self.mask = np.zeros((n, *mask_shape((h, w))), dtype=np.uint8)
        self.stats = np.zeros((n, 3))
        self._no_footprint = np.zeros((h, w), dtype=np.uint8)
        self.poses = np.zeros((n, 3))
        self.log_weights = np.zeros(n)
        self.accumulated = np.zeros(n)
        self._evals = np.zeros(n, dtype=np.int64)
        self.offsets = beam_offsets(cfg.beams)
        self._cos, self._sin = np.cos(self.offsets), np.sin(self.offsets)
        self.rng = np.random.default_rng(seed)
        self.last_odom = np.zeros(3)
        self._moved = np.zeros(2)  # translation, rotation since the last processed scan
        self._delta = np.zeros(3)
        self.neff = float(n)
        self.updates = 0
        self.processed = 0
        self.resamples = 0
        self.last_copies = 0  # maps copied by the last resampling
        self.started = False

    # -- lifecycle ------------------------------------------------------------

    def start(
        self,
        initial_pose: np.ndarray,
        odometry: np.ndarray,
        ranges: np.ndarray,
        seed: int | None = None,
    ) -> SlamUpdate:
        """Reset to a fresh map; the first scan is registered at the initial pose.
        ``seed``: this session's noise is drawn afresh from it (None: the
        filter's stream runs on from the sessions before)."""
        t0 = time.perf_counter()
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.counts.fill(0)
        self.sums.fill(0)
        self.field.fill(np.nan)
        self.mask.fill(0)
        h, w = self.spec.shape
        self.stats[:] = (0.0, 0.0, float(h * w))
        self.poses[:] = np.asarray(initial_pose, dtype=np.float64)
        self.log_weights[:] = 0.0
        self.accumulated[:] = 0.0
        self.last_odom[:] = odometry
        self._moved[:] = 0.0
        self.neff = float(self.cfg.particles)
        self.updates = self.processed = self.resamples = 0
        self._integrate(self._ranges(ranges))
        self.started = True
        return self._result(True, False, time.perf_counter() - t0, 0)

    def update(self, odometry: np.ndarray, ranges: np.ndarray) -> SlamUpdate:
        """One odometry reading (cumulative pose in the odometry frame) + its scan."""
        if not self.started:
            raise RuntimeError("rbpf: start() before update()")
        t0 = time.perf_counter()
        cfg = self.cfg
        odometry = np.asarray(odometry, dtype=np.float64)
        relative_motion(self.last_odom, odometry, self._delta)
        self.last_odom[:] = odometry
        self._sample_motion(self._delta)
        self._moved += (math.hypot(self._delta[0], self._delta[1]), abs(self._delta[2]))
        self.updates += 1
        if self._moved[0] < cfg.linear_update and self._moved[1] < cfg.angular_update:
            return self._result(False, False, time.perf_counter() - t0, 0)
        self._moved[:] = 0.0
        ranges = self._ranges(ranges)
        s = self.spec
        beams = scan_geometry(ranges, self._cos, self._sin, cfg.usable_range, s.resolution)
        match_particles(
            self.field,
            self.mask,
            s.origin[0],
            s.origin[1],
            s.resolution,
            self.poses,
            beams,
            cfg.sigma,
            cfg.lsigma,
            cfg.kernel_size,
            cfg.lstep,
            cfg.astep,
            cfg.iterations,
            cfg.minimum_score,
            self.log_weights,
            self.accumulated,
            self._evals,
        )
        weights = self.normalized_weights()
        self.neff = float(1.0 / np.sum(weights**2))
        resampled = self.neff < cfg.resample_threshold * cfg.particles
        if resampled:
            self._resample(weights)
        self._integrate(ranges)
        self.processed += 1
        return self._result(True, resampled, time.perf_counter() - t0, int(self._evals.sum()))

    # -- pieces ---------------------------------------------------------------

    def _ranges(self, ranges: np.ndarray) -> np.ndarray:
        ranges = np.ascontiguousarray(ranges, dtype=np.float64)
        if ranges.shape != (self.cfg.beams,):
            raise ConfigError(f"rbpf: expected {self.cfg.beams} ranges, got shape {ranges.shape}")
        return ranges

    def _sample_motion(self, delta: np.ndarray) -> None:
        """Every particle moves by its own noisy copy of the odometry increment."""
        c = self.cfg
        dx, dy, dth = delta
        if dx == 0.0 and dy == 0.0 and dth == 0.0:
            return
        sx, sy, sth = motion_std(dx, dy, dth, c.srr, c.srt, c.str, c.stt)
        noise = self.rng.standard_normal((c.particles, 3)) * (sx, sy, sth)
        ndx, ndy, ndth = dx + noise[:, 0], dy + noise[:, 1], dth + noise[:, 2]
        th = self.poses[:, 2]
        cos, sin = np.cos(th), np.sin(th)
        self.poses[:, 0] += cos * ndx - sin * ndy
        self.poses[:, 1] += sin * ndx + cos * ndy
        self.poses[:, 2] = np.arctan2(np.sin(th + ndth), np.cos(th + ndth))

    def normalized_weights(self) -> np.ndarray:
        gain = 1.0 / (self.cfg.ogain * self.cfg.particles)
        w = np.exp(gain * (self.log_weights - self.log_weights.max()))
        return w / w.sum()

    def _resample(self, weights: np.ndarray) -> None:
        indices = systematic_resample(weights, float(self.rng.random()))
        order, src, dst = plan_copies(indices)
        if len(src):
            copy_particles(self.counts, self.sums, self.field, self.mask, self.stats, src, dst)
        self.poses[:] = self.poses[order]
        self.accumulated[:] = self.accumulated[order]
        self.log_weights[:] = 0.0
        self.resamples += 1
        self.last_copies = len(src)

    def _integrate(self, ranges: np.ndarray) -> None:
        s, c = self.spec, self.cfg
        integrate_particles(
            self.counts,
            self.sums,
            self.field,
            self.mask,
            self._no_footprint,
            self.stats,
            s.origin[0],
            s.origin[1],
            s.resolution,
            self.poses,
            ranges,
            self.offsets,
            c.max_range,
            c.usable_range,
        )

    # -- results ----------------------------------------------------------------

    def best_index(self) -> int:
        return int(np.argmax(self.accumulated))

    def completeness(self, i: int | None = None) -> float:
        i = self.best_index() if i is None else i
        return min(1.0, self.stats[i, KNOWN] / max(self.spec.complete_cells, 1))

    def _result(self, processed: bool, resampled: bool, seconds: float, evals: int) -> SlamUpdate:
        best = self.best_index()
        return SlamUpdate(
            pose=self.poses[best].copy(),
            completeness=self.completeness(best),
            entropy=float(self.stats[best, ENTROPY]),
            neff=self.neff,
            processed=processed,
            resampled=resampled,
            seconds=seconds,
            evaluations=evals,
        )

    def best_map(self, copy: bool = True) -> OccupancyGrid:
        """The best particle's map as an OccupancyGrid: its counts and stats.
        Its hit-point sums (the scan matcher's) stay here, as they do over
        the wire (``slam.map_reply`` carries the counts): what reads a pose
        source's map reads the counts.

        ``copy`` False: the counts are a read-only view of the particle's
        own, valid until the next update or start (resampling writes other
        particles' maps over them). A planner reads the map once per replan;
        the 2.3 MB copy of a house-sized map was a fifth of its replan."""
        i = self.best_index()
        s = self.spec
        grid = OccupancyGrid(
            s.shape, s.resolution, s.origin, occupied_threshold=self.cfg.occupied_threshold
        )
        if copy:
            grid.counts = self.counts[i].copy()
        else:
            grid.counts = self.counts[i]
            grid.counts.flags.writeable = False  # the view's flag, not the filter's array
        grid.stats[:] = self.stats[i]
        return grid


def map_spec_for(world, margin_m: float = 1.0, start_index: int = 0) -> MapSpec:
    """The session geometry an actor asks for: the world's bounds plus a margin
    for drift, its cell size, and the footprint's cell count. Nothing else of
    the world reaches the filter."""
    m = int(round(margin_m / world.resolution))
    h, w = world.shape
    return MapSpec(
        shape=(h + 2 * m, w + 2 * m),
        resolution=world.resolution,
        origin=(world.origin[0] - m * world.resolution, world.origin[1] - m * world.resolution),
        complete_cells=world.footprint_cells(start_index),
    )
