"""``ros2 sim``: the project's simulator as a ROS 2 robot.

Every step of simulated time it publishes ``/clock``, ``/tf`` (``odom ->
base_link``), ``/odom`` (the drifting wheel odometry, in an ``odom`` frame
that starts at the robot) and ``/scan`` (the noisy 360 deg LiDAR; no return
is +inf, REP 117), and drives with the newest ``/cmd_vel`` (Twist or
TwistStamped; the robot stops when none came for ``cmd_timeout``). Real time
by default; ``real_time_factor`` runs faster (or slower).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace

import numpy as np

from curiosity_mapper.common.catalog import resolve_world
from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.ros2 import graph, messages
from curiosity_mapper.common.sim import SimConfig, Simulator
from curiosity_mapper.ros2.node import Node


@dataclass
class SimNodeConfig:
    """The simulated robot."""

    world: str = param("env2", "env1|env2|env3, flat:SEED or a map_server YAML path")
    start: int = param(0, "which of the world's starts the robot begins at")
    rate: float = param(10.0, "simulation steps (scans, odometry) per simulated second")
    real_time_factor: float = param(1.0, "simulated seconds per wall-clock second")
    cmd_timeout: float = param(1.0, "stop when no /cmd_vel came for this long, simulated s")
    seed: int = param(0, "seed of the odometry and range noise")
    node_name: str = param("curiosity_sim", "the ROS node name")

    def __post_init__(self) -> None:
        if not (self.rate > 0 and self.real_time_factor > 0 and self.cmd_timeout > 0):
            raise ConfigError("ros2 sim: --rate, --real-time-factor, --cmd-timeout must be > 0")


class SimNode:
    """A simulated robot publishing what a TurtleBot's drivers publish."""

    def __init__(self, cfg: SimNodeConfig, node: Node, world=None) -> None:
        self.cfg, self.node = cfg, node
        world = world or sim_world(cfg)
        base = SimConfig()
        period = 1.0 / cfg.rate
        substeps = max(1, math.ceil(base.robot.substeps * period / base.robot.control_period))
        robot = replace(base.robot, control_period=period, substeps=substeps)
        self.sim = Simulator(world, replace(base, robot=robot))
        self.sim.reset(world.starts[cfg.start], np.random.default_rng(cfg.seed))
        self.odom_origin = messages.inverse(self.sim.odom)  # the odom frame starts at the robot
        self._cmd = (0.0, 0.0, -math.inf)  # v, w, simulated time received (s)
        self.t_ns = 0
        self.pub = {
            "clock": node.publisher("/clock", messages.CLOCK),
            "tf": node.publisher("/tf", messages.TF_MESSAGE, graph.QoS(depth=100)),
            "odom": node.publisher("/odom", messages.ODOMETRY),
            "scan": node.publisher("/scan", messages.LASER_SCAN, graph.SENSOR_QOS),
        }
        for msgtype in (messages.TWIST, messages.TWIST_STAMPED):
            node.subscribe("/cmd_vel", msgtype, self._on_cmd)

    def _on_cmd(self, msg) -> None:  # zenoh thread
        v, w = messages.velocity(msg)
        if not (math.isfinite(v) and math.isfinite(w)):
            self.node.problem("/cmd_vel: a non-finite velocity (ignored)")
            return
        self._cmd = (v, w, self.t_ns / 1e9)

    def step(self) -> None:
        """One period: drive, then publish clock, transform, odometry and scan."""
        robot = self.sim.cfg.robot
        v, w, since = self._cmd
        if self.t_ns / 1e9 - since > self.cfg.cmd_timeout:
            v = w = 0.0
        v = min(max(v, -robot.v_max), robot.v_max)
        w = min(max(w, -robot.w_max), robot.w_max)
        before = self.sim.odom.copy()
        self.sim.step_velocity(v, w)
        self.t_ns += round(1e9 / self.cfg.rate)
        t = self.t_ns
        odom = messages.chain(self.odom_origin, self.sim.odom)
        moved = messages.chain(messages.inverse(before), self.sim.odom)
        dt = 1.0 / self.cfg.rate
        lidar = self.sim.cfg.lidar
        ranges = np.where(self.sim.ranges >= lidar.max_range, np.inf, self.sim.ranges)
        self.pub["clock"].publish(messages.clock(t))
        self.pub["tf"].publish(messages.transforms(t, [("odom", "base_link", odom)]))
        self.pub["odom"].publish(
            messages.odometry(t, odom, math.hypot(*moved[:2]) / dt, moved[2] / dt)
        )
        self.pub["scan"].publish(
            messages.laser_scan(t, "base_link", ranges, lidar.min_range, lidar.max_range, dt)
        )

    def run(self, stop: threading.Event) -> None:
        """Steps paced to the wall clock at the real-time factor, until ``stop``."""
        w = self.sim.world
        self.node.log.info(
            "robot in %s at start %d (%.2f, %.2f), %g steps/s, real-time factor %g",
            w.name, self.cfg.start, *self.sim.pose[:2], self.cfg.rate, self.cfg.real_time_factor,
        )  # fmt: skip
        t0 = time.monotonic()
        while not stop.is_set():
            self.step()
            delay = t0 + self.t_ns / 1e9 / self.cfg.real_time_factor - time.monotonic()
            if delay > 0:
                stop.wait(delay)


def sim_world(cfg: SimNodeConfig):
    """The world and start ``cfg`` names, checked (a bad one is refused before
    the node looks for its router)."""
    world = resolve_world(cfg.world)
    if not 0 <= cfg.start < len(world.starts):
        raise ConfigError(f"{world.name} has {len(world.starts)} starts, no start {cfg.start}")
    return world


def main(cfg: SimNodeConfig, endpoint: str, stop: threading.Event) -> None:
    world = sim_world(cfg)
    with Node(cfg.node_name, endpoint, use_clock=False) as node:
        SimNode(cfg, node, world).run(stop)
