"""Unicycle robot: configs, motion with collision, and wheel-odometry drift.

Defaults describe a small indoor robot (TurtleBot/Kobuki class): 0.15 m
footprint radius, up to 0.4 m/s forward and 1.0 rad/s turning, one action held
for 0.5 s and integrated in 10 sub-steps so the robot never tunnels through a
0.1 m wall. The paper does not give these (its robot lives in Gazebo), so they
are ours, chosen so 500 actions cover an apartment with room to spare.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError


@dataclass
class RobotConfig:
    """Body and actuation of the simulated robot."""

    radius: float = param(0.15, "footprint radius, metres (disk)")
    v_max: float = param(0.4, "linear velocity for a sigmoid output of 1, m/s")
    w_max: float = param(1.0, "angular velocity for a tanh output of +-1, rad/s")
    control_period: float = param(0.5, "seconds one action is held")
    substeps: int = param(10, "integration sub-steps per action (collision checks)")

    def __post_init__(self) -> None:
        if not (self.radius > 0 and self.v_max >= 0 and self.w_max >= 0):
            raise ConfigError(f"robot: need radius > 0 and v_max, w_max >= 0, got {self}")
        if not (self.control_period > 0 and self.substeps >= 1):
            raise ConfigError(f"robot: need control_period > 0 and substeps >= 1, got {self}")


@dataclass
class LidarConfig:
    """The 360 deg scanner (paper Table 2)."""

    beams: int = param(80, "beams over 360 deg")
    min_range: float = param(0.2, "readings are clipped below this, metres")
    max_range: float = param(10.0, "no return beyond this, metres")
    noise_std: float = param(0.01, "Gaussian range noise, metres")

    def __post_init__(self) -> None:
        if self.beams < 1 or not (0 <= self.min_range < self.max_range) or self.noise_std < 0:
            raise ConfigError(
                f"lidar: need beams >= 1, 0 <= min_range < max_range, noise_std >= 0, got {self}"
            )


@dataclass
class OdometryConfig:
    """Wheel-odometry error in gmapping's motion-model form (per action).

    Standard deviations of the robot-frame increment: x: srr|dx| + str|dth| +
    0.3 srr|dy|; y: srr|dy| + str|dth| + 0.3 srr|dx|; th: stt|dth| + srt*dist.
    Half of gmapping's filter defaults, so the filter's model over-covers the
    true noise as it should.
    """

    srr: float = param(0.05, "translation error per metre travelled")
    srt: float = param(0.1, "rotation error (rad) per metre travelled")
    str: float = param(0.05, "translation error (m) per radian turned")
    stt: float = param(0.1, "rotation error per radian turned")

    def __post_init__(self) -> None:
        if min(self.srr, self.srt, self.str, self.stt) < 0:
            raise ConfigError(f"odometry: noise parameters must be >= 0, got {self}")


@nb.njit(cache=True, nogil=True)
def disk_collides(solid, ox, oy, res, x, y, radius):
    """True when the disk overlaps a solid cell (or leaves the grid)."""
    rows, cols = solid.shape
    c0 = int(math.floor((x - radius - ox) / res))
    c1 = int(math.floor((x + radius - ox) / res))
    r0 = int(math.floor((y - radius - oy) / res))
    r1 = int(math.floor((y + radius - oy) / res))
    if c0 < 0 or r0 < 0 or c1 >= cols or r1 >= rows:
        return True
    r2 = radius * radius
    for iy in range(r0, r1 + 1):
        cy0 = oy + iy * res
        ny = min(max(y, cy0), cy0 + res) - y
        for ix in range(c0, c1 + 1):
            if solid[iy, ix]:
                cx0 = ox + ix * res
                nx = min(max(x, cx0), cx0 + res) - x
                if nx * nx + ny * ny < r2:
                    return True
    return False


@nb.njit(cache=True, nogil=True)
def advance(solid, ox, oy, res, pose, v, w, period, substeps, radius):
    """Integrate the unicycle for one action in place; return (distance, collided).

    Each sub-step follows the exact arc. A sub-step whose end pose would overlap
    a wall is not taken: translation stops for the rest of the action (a bumper
    stop) while the heading still turns, which a disk can always do.
    """
    h = period / substeps
    dist = 0.0
    collided = False
    for _ in range(substeps):
        x, y, th = pose[0], pose[1], pose[2]
        if collided or v == 0.0:
            pose[2] = th + w * h
            continue
        if abs(w) > 1e-9:
            nx = x + v / w * (math.sin(th + w * h) - math.sin(th))
            ny = y - v / w * (math.cos(th + w * h) - math.cos(th))
        else:
            nx = x + v * h * math.cos(th)
            ny = y + v * h * math.sin(th)
        if disk_collides(solid, ox, oy, res, nx, ny, radius):
            collided = True
            pose[2] = th + w * h
            continue
        dist += math.hypot(nx - x, ny - y)
        pose[0], pose[1], pose[2] = nx, ny, th + w * h
    pose[2] = math.atan2(math.sin(pose[2]), math.cos(pose[2]))
    return dist, collided


@nb.njit(cache=True, nogil=True)
def relative_motion(p0, p1, out):
    """Increment from pose p0 to p1 in p0's frame: out = (dx, dy, dth)."""
    c, s = math.cos(p0[2]), math.sin(p0[2])
    ddx, ddy = p1[0] - p0[0], p1[1] - p0[1]
    out[0] = c * ddx + s * ddy
    out[1] = -s * ddx + c * ddy
    out[2] = math.atan2(math.sin(p1[2] - p0[2]), math.cos(p1[2] - p0[2]))


@nb.njit(cache=True, nogil=True)
def compose(pose, delta):
    """pose <- pose (+) delta, delta given in the pose's frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    pose[0] += c * delta[0] - s * delta[1]
    pose[1] += s * delta[0] + c * delta[1]
    th = pose[2] + delta[2]
    pose[2] = math.atan2(math.sin(th), math.cos(th))


@nb.njit(cache=True, nogil=True)
def motion_std(dx, dy, dth, srr, srt, s_tr, stt):
    """gmapping's motion model: standard deviations (x, y, theta) of the noise
    on a robot-frame increment. The simulator's odometry drift and the RBPF's
    particle sampling both use it."""
    sx = srr * abs(dx) + s_tr * abs(dth) + 0.3 * srr * abs(dy)
    sy = srr * abs(dy) + s_tr * abs(dth) + 0.3 * srr * abs(dx)
    sth = stt * abs(dth) + srt * math.sqrt(dx * dx + dy * dy)
    return sx, sy, sth


@nb.njit(cache=True, nogil=True)
def perturb_motion(delta, srr, srt, s_tr, stt, n0, n1, n2):
    """:func:`motion_std` noise applied in place to a robot-frame increment,
    with standard normals n0..n2 supplied by the caller (seeded upstream)."""
    dx, dy, dth = delta[0], delta[1], delta[2]
    sx, sy, sth = motion_std(dx, dy, dth, srr, srt, s_tr, stt)
    delta[0] = dx + sx * n0
    delta[1] = dy + sy * n1
    delta[2] = dth + sth * n2


def action_to_velocity(action: np.ndarray, cfg: RobotConfig) -> tuple[float, float]:
    """Raw policy outputs (sigmoid in [0, 1], tanh in [-1, 1]) to (v, w)."""
    a0 = min(max(float(action[0]), 0.0), 1.0)
    a1 = min(max(float(action[1]), -1.0), 1.0)
    return a0 * cfg.v_max, a1 * cfg.w_max


def wrap_angle(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))
