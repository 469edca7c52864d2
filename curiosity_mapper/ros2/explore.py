"""``ros2 explore``: any policy of the project as a ROS 2 exploration node.

Subscribes ``/scan``, ``/odom``, ``/map`` (transient local) and ``/tf`` (for
``map -> odom``); every ``period`` seconds it builds the observation the
policy was trained on, as the env does (:mod:`actors.env`): the scan
resampled to the policy's beams, the pose in the map frame (``map -> odom``
composed with the odometry), the previous action, the remaining map fraction
(known area of ``/map`` against ``floor_area``), the fraction of actions left
and, for policies trained with them, frontier sectors, field and map crop
from a map integrated at that pose. A classical planner plans on ``/map``
itself. The action goes out on ``/cmd_vel`` (Twist, or TwistStamped with
``stamped``). When the policy reports exploration done, or no scan or
odometry came for ``timeout`` seconds, the robot is stopped and that is
logged once.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from curiosity_mapper.actors.env import EnvConfig, environment_spec, frontier_map
from curiosity_mapper.actors.planners import ALIASES, planner_names
from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.robot import action_to_velocity
from curiosity_mapper.common.ros2 import graph, messages
from curiosity_mapper.common.world import FREE, World
from curiosity_mapper.ros2.node import Node

# evaluate's names, without importing it (and torch) before a node is built
POLICY_NAMES = (*planner_names(), *ALIASES, "random")


@dataclass
class ExploreNodeConfig:
    """The exploration node."""

    policy: str = param("frontier", f"a policy file or one of: {', '.join(POLICY_NAMES)}")
    stamped: bool = param(False, "publish geometry_msgs/TwistStamped instead of Twist")
    period: float = param(0.5, "seconds between decisions (the policies' control period)")
    timeout: float = param(5.0, "stop the robot when no /scan or /odom came for this long, s")
    floor_area: float = param(70.0, "learned policies: the floor area a complete map covers, m2")
    max_actions: int = param(500, "learned policies: the action budget they count down")
    seed: int = param(0, "seed of the random policy")
    node_name: str = param("curiosity_explore", "the ROS node name")

    def __post_init__(self) -> None:
        if not (self.period > 0 and self.timeout > 0 and self.floor_area > 0):
            raise ConfigError("ros2 explore: --period, --timeout and --floor-area must be > 0")


class _View:
    """The part of an env a policy reads: its config and its pose source's map."""

    def __init__(self, cfg: EnvConfig) -> None:
        self.cfg, self.pose_source, self.grid = cfg, self, None

    def map(self):
        return self.grid


class ExploreNode:
    def __init__(self, cfg: ExploreNodeConfig, node: Node) -> None:
        from curiosity_mapper.evaluate import (
            BUILTIN_POLICIES,
            eval_config_for,
            is_actor_file,
            make_policy,
        )

        self.cfg, self.node = cfg, node
        if cfg.policy not in BUILTIN_POLICIES and not Path(cfg.policy).is_file():
            raise ConfigError(f"--policy: no such policy file: {cfg.policy}")
        learned = is_actor_file(cfg.policy)  # an explorer file reads the map, as a planner
        env_cfg = eval_config_for(cfg.policy)[0] if learned else EnvConfig()
        self.env = _View(replace(env_cfg, max_actions=cfg.max_actions))
        self.spec = environment_spec(self.env.cfg)
        self.policy = make_policy(cfg.policy, self.env, cfg.seed)
        self.policy.reset()
        self.features = frontier_map(self.env.cfg) if learned else None
        self.at = self.spec.slices()
        self.obs = np.zeros(self.spec.obs_dim, np.float32)
        self.prev_action = np.zeros(2, np.float32)
        self.actions = 0
        self.scan = self.odom = self.map_to_odom = None
        self.heard = time.monotonic()  # wall time of the last scan or odometry
        self.said: set[str] = set()  # the states logged once
        self.moving = False
        msgtype = messages.TWIST_STAMPED if cfg.stamped else messages.TWIST
        self.cmd_type = msgtype
        self.pub_cmd = node.publisher("/cmd_vel", msgtype)
        node.subscribe("/scan", messages.LASER_SCAN, self._on_scan, graph.SENSOR_QOS)
        node.subscribe("/odom", messages.ODOMETRY, self._on_odom)
        node.subscribe("/map", messages.OCCUPANCY_GRID, self._on_map, graph.LATCHED_QOS)
        node.subscribe("/tf", messages.TF_MESSAGE, self._on_tf, graph.QoS(depth=100))

    # -- zenoh threads: keep the newest of each ------------------------------------

    def _on_scan(self, msg) -> None:
        ranges, invalid = messages.resample_scan(msg, self.spec.beams, self.spec.max_range)
        if invalid:
            self.node.problem("/scan: beams with NaN, -inf or zero readings (read as max range)")
        self.scan = np.where(np.isnan(ranges), self.spec.max_range, ranges)
        self.heard = time.monotonic()

    def _on_odom(self, msg) -> None:
        pose = messages.pose_of(msg.pose.pose)
        if np.isfinite(pose).all():
            self.odom = pose
            self.heard = time.monotonic()

    def _on_map(self, msg) -> None:
        self.env.grid = messages.grid_of(msg)

    def _on_tf(self, msg) -> None:
        for tf in msg.transforms:
            if tf.header.frame_id.lstrip("/") == "map" and tf.child_frame_id.lstrip("/") == "odom":
                self.map_to_odom = messages.transform_pose(tf)

    # -- deciding ---------------------------------------------------------------------

    def once(self, key: str, message: str, *args) -> None:
        if key not in self.said:
            self.said.add(key)
            self.node.log.info(message, *args)

    def observe(self, pose: np.ndarray) -> np.ndarray:
        """The env's observation (:meth:`ApartmentExploreEnv._observe`) from ROS data."""
        o, at, grid, ranges = self.obs, self.at, self.env.grid, self.scan
        o[at["ranges"]] = ranges
        o[at["pose_estimate"]] = (
            pose[0],
            pose[1],
            math.atan2(math.sin(pose[2]), math.cos(pose[2])),
        )
        o[at["previous_action"]] = self.prev_action
        known = grid.known_cells * grid.resolution**2
        o[at["remaining_map_fraction"]] = np.clip(1.0 - known / self.cfg.floor_area, 0.0, 1.0)
        left = max(self.cfg.max_actions - self.actions, 0) / self.cfg.max_actions
        o[at["actions_left_fraction"]] = left
        if self.features is not None:
            if self.features.grid is None:  # its own map, on /map's cells
                h, w = grid.hits.shape
                cells = np.full((h, w), FREE, np.int8)
                self.features.reset(World("ros", cells, grid.resolution, grid.origin, [pose]), 0)
            offsets = 2 * np.pi * np.arange(self.spec.beams) / self.spec.beams
            parts = self.features.observe(
                pose, ranges.astype(np.float64), offsets, self.spec.max_range
            )
            for name, value in zip(
                ("frontier_sectors", "frontier_field", "map_crop"), parts, strict=True
            ):
                if name in at:
                    o[at[name]] = value
        return o.copy()

    def stop_robot(self) -> None:
        if self.moving:
            self.publish(0.0, 0.0)
            self.moving = False

    def publish(self, v: float, w: float) -> None:
        if self.cmd_type == messages.TWIST_STAMPED:
            self.pub_cmd.publish(messages.twist_stamped(self.node.now_ns(), "base_link", v, w))
        else:
            self.pub_cmd.publish(messages.twist(v, w))
        self.moving = bool(v or w)

    def decide(self) -> None:
        if time.monotonic() - self.heard > self.cfg.timeout:
            self.stop_robot()
            self.once("timeout", "no /scan or /odom for %g s: robot stopped", self.cfg.timeout)
            return
        self.said.discard("timeout")
        missing = [
            name for name, value in
            (("/scan", self.scan), ("/odom", self.odom), ("/map", self.env.grid),
             ("/tf map -> odom", self.map_to_odom))
            if value is None
        ]  # fmt: skip
        if missing:
            self.once("wait " + ",".join(missing), "waiting for %s", ", ".join(missing))
            return
        if self.policy.finished:
            return
        pose = messages.chain(self.map_to_odom, self.odom)
        action = np.asarray(self.policy(self.observe(pose)), np.float32).reshape(2)
        if self.policy.finished:
            self.stop_robot()
            self.once("done", "exploration done after %d actions: robot stopped", self.actions)
            return
        self.actions += 1
        self.prev_action[:] = action
        self.publish(*action_to_velocity(action, self.env.cfg.sim.robot))

    def run(self, stop: threading.Event) -> None:
        """A decision every ``period`` of the node's time (``/clock``'s when it ticks)."""
        self.node.log.info("exploring with %s every %g s", self.cfg.policy, self.cfg.period)
        period, last = round(self.cfg.period * 1e9), None
        while not stop.wait(0.01):
            now = self.node.now_ns()
            if last is None or now - last >= period or now < last:  # < : the clock went back
                last = now
                self.decide()
        self.stop_robot()


def main(cfg: ExploreNodeConfig, endpoint: str, stop: threading.Event) -> None:
    with Node(cfg.node_name, endpoint) as node:
        ExploreNode(cfg, node).run(stop)
