"""Pose sources that run in the actor's process."""

from __future__ import annotations

import time

import numpy as np

from curiosity_mapper.common.interfaces import PoseEstimate, PoseSource
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.common.sim import Simulator


class GroundTruthPoseSource(PoseSource):
    """Mapping with known poses: the true pose, every scan integrated."""

    def __init__(self, sim: Simulator, occupied_threshold: float = 0.6) -> None:
        self.sim = sim
        self.occupied_threshold = occupied_threshold
        self.grid: OccupancyGrid | None = None
        self._key: tuple | None = None

    def reset(self, world, start_index, initial_pose, odometry, ranges, seed=None) -> PoseEstimate:
        key = (id(world), start_index)
        if self.grid is None or self._key != key:
            self.grid = OccupancyGrid.for_world(
                world, start_index, occupied_threshold=self.occupied_threshold
            )
            self._key = key
        else:
            self.grid.reset()
        return self.update(odometry, ranges)

    def update(self, odometry: np.ndarray, ranges: np.ndarray) -> PoseEstimate:
        t0 = time.perf_counter()
        lidar = self.sim.cfg.lidar
        self.grid.integrate(
            self.sim.pose, ranges, self.sim.offsets, lidar.max_range, lidar.max_range
        )
        return PoseEstimate(
            pose=self.sim.pose.copy(),
            completeness=self.grid.completeness(),
            entropy=self.grid.entropy,
            processed=True,
            seconds=time.perf_counter() - t0,
        )

    def map(self) -> OccupancyGrid:
        return self.grid
