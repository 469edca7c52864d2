"""The simulated robot in a world: motion, LiDAR and drifting odometry.

One action is one call of the fused numba kernel :func:`sim_step` (motion with
collision, odometry noise, ray casting, range noise), so the Python overhead
per step is one dispatch plus one draw of normals from the seeded generator.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.raycast import beam_offsets, cast_scan
from curiosity_mapper.common.robot import (
    LidarConfig,
    OdometryConfig,
    RobotConfig,
    action_to_velocity,
    advance,
    compose,
    disk_collides,
    perturb_motion,
    relative_motion,
)
from curiosity_mapper.common.world import World


@dataclass
class SimConfig:
    """Robot, scanner and odometry of the simulator."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)


@nb.njit(cache=True, nogil=True)
def sim_step(
    solid,
    ox,
    oy,
    res,
    pose,
    odom,
    v,
    w,
    period,
    substeps,
    radius,
    offsets,
    min_range,
    max_range,
    noise_std,
    odom_noise,
    normals,
    scratch,
    ranges,
):
    """Advance ``pose`` by one action, drift ``odom`` by the noisy increment and
    write the noisy scan into ``ranges``. Returns (distance, collided).

    ``normals`` holds len(offsets) + 3 standard normals (ranges, then odometry);
    ``scratch`` is a (2, 3) work array.
    """
    before = scratch[0]
    delta = scratch[1]
    before[:] = pose
    dist, collided = advance(solid, ox, oy, res, pose, v, w, period, substeps, radius)
    relative_motion(before, pose, delta)
    n = offsets.shape[0]
    perturb_motion(
        delta,
        odom_noise[0],
        odom_noise[1],
        odom_noise[2],
        odom_noise[3],
        normals[n],
        normals[n + 1],
        normals[n + 2],
    )
    compose(odom, delta)
    cast_scan(solid, ox, oy, res, pose[0], pose[1], pose[2], offsets, max_range, ranges)
    for i in range(n):
        r = ranges[i]
        if r >= max_range:
            continue  # no return: the driver reports max range
        r += noise_std * normals[i]
        ranges[i] = min(max(r, min_range), max_range)
    return dist, collided


class Simulator:
    """A robot in a world. Ground truth lives here and nowhere downstream."""

    def __init__(self, world: World, cfg: SimConfig | None = None) -> None:
        self.world = world
        self.cfg = cfg or SimConfig()
        self.offsets = beam_offsets(self.cfg.lidar.beams)
        o = self.cfg.odometry
        self._odom_noise = np.array([o.srr, o.srt, o.str, o.stt], dtype=np.float64)
        self._scratch = np.zeros((2, 3))
        self.pose = np.zeros(3)
        self.odom = np.zeros(3)
        self.ranges = np.zeros(self.cfg.lidar.beams)
        self.rng = np.random.default_rng(0)

    def check_start(self, pose: np.ndarray) -> None:
        """Raise ValueError when the robot disk does not fit at ``pose``."""
        w = self.world
        if disk_collides(w.solid, *w.origin, w.resolution, pose[0], pose[1], self.cfg.robot.radius):
            raise ConfigError(
                f"start ({pose[0]:.2f}, {pose[1]:.2f}) of {w.name}: the robot "
                f"(radius {self.cfg.robot.radius} m) overlaps a wall"
            )

    def reset(self, pose: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Place the robot; odometry starts at the true pose. Returns the first scan."""
        pose = np.asarray(pose, dtype=np.float64)
        self.check_start(pose)
        self.rng = rng
        self.pose[:] = pose
        self.odom[:] = pose
        self.step_velocity(0.0, 0.0)
        return self.ranges

    def step(self, action: np.ndarray) -> tuple[float, bool]:
        """Hold a raw policy action for one control period."""
        v, w = action_to_velocity(action, self.cfg.robot)
        return self.step_velocity(v, w)

    def step_velocity(self, v: float, w: float) -> tuple[float, bool]:
        """Hold (v, w) for one control period; returns (distance, collided).
        Results: ``pose`` (truth), ``odom`` (drifting), ``ranges`` (noisy scan)."""
        r, lidar, world = self.cfg.robot, self.cfg.lidar, self.world
        normals = self.rng.standard_normal(lidar.beams + 3)
        dist, collided = sim_step(
            world.solid,
            world.origin[0],
            world.origin[1],
            world.resolution,
            self.pose,
            self.odom,
            v,
            w,
            r.control_period,
            r.substeps,
            r.radius,
            self.offsets,
            lidar.min_range,
            lidar.max_range,
            lidar.noise_std,
            self._odom_noise,
            normals,
            self._scratch,
            self.ranges,
        )
        return float(dist), bool(collided)
