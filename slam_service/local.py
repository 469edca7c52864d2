"""The in-process RBPF pose source (tests, evaluation, serial runs)."""

from __future__ import annotations

from curiosity_mapper.common.interfaces import PoseEstimate, PoseSource
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.slam_service.rbpf import RBPF, RbpfConfig, SlamUpdate, map_spec_for


class RbpfPoseSource(PoseSource):
    """The same filter the service runs, called directly."""

    def __init__(self, cfg: RbpfConfig | None = None, map_margin: float = 1.0, seed: int = 0):
        self.cfg = cfg or RbpfConfig()
        self.map_margin = map_margin
        self.seed = seed
        self.filter: RBPF | None = None
        self._episode = 0

    def reset(self, world, start_index, initial_pose, odometry, ranges, seed=None) -> PoseEstimate:
        spec = map_spec_for(world, self.map_margin, start_index)
        self._episode += 1
        if seed is None:
            seed = self.seed + self._episode
        if self.filter is None or self.filter.spec.shape != spec.shape:
            self.filter = RBPF(self.cfg, spec)
        else:
            self.filter.spec = spec
        # A reused filter draws this episode's noise afresh, as a service session does.
        return _estimate(self.filter.start(initial_pose, odometry, ranges, seed=seed))

    def update(self, odometry, ranges) -> PoseEstimate:
        return _estimate(self.filter.update(odometry, ranges))

    def map(self) -> OccupancyGrid:
        return self.filter.best_map(copy=False)  # read-only, until the next update

    def particles(self):
        return self.filter.poses.copy()


def _estimate(u: SlamUpdate) -> PoseEstimate:
    return PoseEstimate(u.pose, u.completeness, u.entropy, u.processed, u.neff, u.seconds)
