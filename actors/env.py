"""The apartment-exploration task as a Gymnasium env (paper section 4).

Observation (Eq. 8), float32: 80 LiDAR ranges, the pose estimate (x, y,
theta), the previous action (2 raw policy outputs), the remaining map fraction
1 - zeta and the fraction of actions left; with ``frontier_sectors`` F > 0,
F more: the free-path length to the nearest frontier in each of F sectors (where the
unexplored map lies; :mod:`~curiosity_mapper.actors.map_sectors`); with
``frontier_field`` G > 0, G more: the slope of the path cost to the nearest
frontier in G directions (which way is downhill to it;
:mod:`~curiosity_mapper.actors.frontier_field`); with ``map_crop`` K > 0,
K x K more: that map around the robot in its own frame
(:mod:`~curiosity_mapper.actors.map_crop`). Action:
the policy's raw outputs, a sigmoid in [0, 1] (forward speed) and a tanh in
[-1, 1] (turn rate).
An episode ends (terminated) at completeness >= 0.93 or a crash, and is
truncated after 500 actions. With ``explored_stop`` N > 0 an episode also
ends (terminated, ``info["explored"]``) once that map has
had no reachable frontier for N actions in a row: the robot's own "nothing
left to explore", the rule a frontier explorer stops by.

Pose and map come from a :class:`~common.interfaces.PoseSource`: ground truth
with known-pose mapping by default, the RBPF when one is plugged in. Rewards
and termination see only what that source estimates.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import gymnasium as gym
import numpy as np

from curiosity_mapper.actors.map_sectors import FrontierMap
from curiosity_mapper.actors.pose_sources import GroundTruthPoseSource
from curiosity_mapper.actors.rewards import (
    CuriosityReward,
    RewardConfig,
    RewardContext,
    make_reward,
)
from curiosity_mapper.common.catalog import is_pool, resolve_world
from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.interfaces import PoseEstimate, PoseSource, PoseSourceLost
from curiosity_mapper.common.occupancy import completeness_on
from curiosity_mapper.common.render import render_rgb, save_png
from curiosity_mapper.common.sim import SimConfig, Simulator
from curiosity_mapper.common.spec import ACTION_HIGH, ACTION_LOW, EnvironmentSpec
from curiosity_mapper.common.world import World

POSE_LIMIT = 100.0  # |x|, |y| bound declared for the pose estimate, metres


@dataclass
class EnvConfig:
    """The exploration task."""

    world: str = param(
        "env1",
        "env1|env2|env3, procedural[:SEED], flat:SEED, flat:train (a new training flat "
        "every episode) or a map_server YAML path",
    )
    start: str = param(
        "fixed",
        "fixed (start 0) or random (one of the world's starts)",
        choices=["fixed", "random"],
    )
    reward: str = param(
        "curiosity", "reward function", choices=["curiosity", "sparse", "oracle", "infogain"]
    )
    pose_source: str = param(
        "truth",
        "where pose and map come from (truth: known poses; rbpf: SLAM in-process)",
        choices=["truth", "rbpf"],
    )
    max_actions: int = param(500, "actions per episode before truncation")
    completeness_goal: float = param(0.93, "C: the episode succeeds at this completeness")
    crash_distance: float = param(0.2, "z_min: a reading at or below this is a crash, metres")
    frontier_sectors: int = param(
        0,
        "observation += free-path length to the nearest frontier in N sectors around the "
        "robot, from a map the env integrates at the pose estimate (0: off)",
    )
    frontier_cap: float = param(
        10.0, "frontier sectors: path lengths are divided by this (metres), capped at 1"
    )
    frontier_field: int = param(
        0,
        "observation += slope of the path cost to the nearest frontier in N directions "
        "around the robot, -1 downhill .. +1 uphill or blocked, on the same map (0: off)",
    )
    frontier_clearance: float = param(
        0.0,
        "frontier sectors, field and cost search only the blocks whose centre keeps this "
        "many metres from every wall cell (the crash distance: gaps the robot cannot pass "
        "are closed), 0: every free block",
    )
    map_crop: int = param(
        0,
        "observation += a K x K crop of that map around the robot, turned with its heading: "
        "1 solid, -1 free, 0 unknown (0: off)",
    )
    map_crop_cell: float = param(0.1, "map crop: side of one of its squares, metres")
    explored_stop: int = param(
        0,
        "end the episode once the env's frontier map (at the pose estimate) has had no "
        "reachable frontier for N actions in a row (0: off)",
    )
    sim: SimConfig = field(default_factory=SimConfig)
    rewards: RewardConfig = field(default_factory=RewardConfig)

    def check(self) -> None:
        """Raise :class:`ConfigError` saying which setting is out of range (the
        env calls it once, whatever built the config: flags, a file or code)."""
        if self.start not in ("fixed", "random"):
            raise ConfigError(f"start must be 'fixed' or 'random', got '{self.start}'")
        if self.frontier_sectors < 0 or self.frontier_cap <= 0:
            raise ConfigError("need frontier_sectors >= 0 and frontier_cap > 0")
        if self.map_crop < 0 or not self.map_crop_cell > 0:
            raise ConfigError(
                f"--map-crop takes K >= 0 squares a side and --map-crop-cell a side above 0 m, "
                f"got {self.map_crop} and {self.map_crop_cell:g}"
            )
        if self.frontier_field < 0:
            raise ConfigError(f"need frontier_field >= 0, got {self.frontier_field}")
        if not self.frontier_clearance >= 0:
            raise ConfigError(
                f"--frontier-clearance is >= 0 metres, got {self.frontier_clearance:g}"
            )
        if self.explored_stop < 0:
            raise ConfigError(f"explored_stop must be >= 0 actions, got {self.explored_stop}")


def environment_spec(cfg: EnvConfig) -> EnvironmentSpec:
    """The observation and action spec an env with this config gives."""
    lidar = cfg.sim.lidar
    return EnvironmentSpec(
        lidar.beams,
        max_range=lidar.max_range,
        frontier_sectors=cfg.frontier_sectors,
        frontier_field=cfg.frontier_field,
        map_crop=cfg.map_crop,
        map_crop_cell=cfg.map_crop_cell,
        frontier_clearance=cfg.frontier_clearance,
    )


# Bounds of each named part of the observation (``EnvironmentSpec.layout``);
# the ranges' upper bound is the spec's max_range.
_BOUNDS = {
    "pose_estimate": ((-POSE_LIMIT, -POSE_LIMIT, -np.pi), (POSE_LIMIT, POSE_LIMIT, np.pi)),
    "previous_action": (ACTION_LOW, ACTION_HIGH),
    "remaining_map_fraction": (0.0, 1.0),
    "actions_left_fraction": (0.0, 1.0),
    "frontier_sectors": (0.0, 1.0),
    "frontier_field": (-1.0, 1.0),
    "map_crop": (-1.0, 1.0),
}


def observation_space(spec: EnvironmentSpec) -> gym.spaces.Box:
    """The observation Box, assembled part by part from the spec's layout."""
    low = np.empty(spec.obs_dim, dtype=np.float32)
    high = np.empty(spec.obs_dim, dtype=np.float32)
    bounds = {**_BOUNDS, "ranges": (0.0, spec.max_range)}
    for part in spec.layout():
        at = slice(part["start"], part["start"] + part["size"])
        low[at], high[at] = bounds[part["name"]]
    return gym.spaces.Box(low, high, dtype=np.float32)


def frontier_map(cfg: EnvConfig) -> FrontierMap | None:
    """The env's own map at the pose estimate, when an optional observation part
    (frontier sectors, field, map crop) or the explored stop reads it."""
    want_cost = cfg.explored_stop > 0  # the stop reads the path cost to a frontier
    if not (cfg.frontier_sectors or cfg.frontier_field or want_cost or cfg.map_crop):
        return None
    return FrontierMap(
        cfg.frontier_sectors,
        cfg.frontier_cap,
        cfg.frontier_field,
        want_cost,
        cfg.map_crop,
        cfg.map_crop_cell,
        cfg.frontier_clearance,
    )


def config_for_spec(cfg: EnvConfig, spec: EnvironmentSpec) -> EnvConfig:
    """``cfg`` with the optional observation parts a policy was trained on."""
    return replace(
        cfg,
        frontier_sectors=spec.frontier_sectors,
        frontier_field=spec.frontier_field,
        map_crop=spec.map_crop,
        map_crop_cell=spec.map_crop_cell,
        frontier_clearance=spec.frontier_clearance,
    )


class ApartmentExploreEnv(gym.Env):
    """A LiDAR robot mapping an apartment; see the module docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        cfg: EnvConfig | None = None,
        render_mode: str | None = None,
        pose_source: str | PoseSource | Callable[[Simulator], PoseSource] | None = None,
        **overrides,
    ) -> None:
        cfg = cfg or EnvConfig()
        if isinstance(pose_source, str):  # a name is a config field like the others
            overrides["pose_source"], pose_source = pose_source, None
        if overrides:
            cfg = EnvConfig(**{**cfg.__dict__, **overrides})
        cfg.check()
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.cfg = cfg
        self.render_mode = render_mode
        # A pool (flat:train) is drawn from again at every reset, with the
        # env's own seeded generator; the first draw only sizes the simulator.
        self._pool = is_pool(cfg.world)
        self.world: World = resolve_world(cfg.world, np.random.default_rng(0))
        self.sim = Simulator(self.world, cfg.sim)
        self.pose_source = self._pose_source(pose_source)
        self.frontiers = frontier_map(cfg)
        self._unreachable = 0  # actions in a row without a reachable frontier
        self.reward_fn = make_reward(cfg.reward, cfg.rewards)
        self.environment_spec = environment_spec(cfg)
        self.observation_space = observation_space(self.environment_spec)
        self.action_space = gym.spaces.Box(
            np.array([0.0, -1.0], np.float32), np.array([1.0, 1.0], np.float32), dtype=np.float32
        )
        self._slices = self.environment_spec.slices()
        self._obs = np.zeros(self.environment_spec.obs_dim, dtype=np.float32)
        self._prev_action = np.zeros(2, dtype=np.float32)
        self._estimate: PoseEstimate | None = None
        # Milliseconds the last observation's optional parts took (0 with the
        # paper's Eq. 8 alone); kept out of ``info``, which must be deterministic.
        self.features_ms = 0.0
        self.start_index = 0
        self.actions = 0
        self.length = 0.0
        self.trajectory: list[np.ndarray] = []
        self.estimates: list[np.ndarray] = []

    # -- Gymnasium API -------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        if "world" in options or self._pool:
            world = resolve_world(options.get("world", self.cfg.world), self.np_random)
            if world is not self.world:
                self.world = world
                self.sim.world = world
        start = options.get("start", self.cfg.start)
        n_starts = len(self.world.starts)
        if start == "fixed":
            self.start_index = 0
        elif start == "random":
            self.start_index = int(self.np_random.integers(n_starts))
        elif isinstance(start, (int, np.integer)) and 0 <= int(start) < n_starts:
            self.start_index = int(start)
        else:
            raise ConfigError(
                f"start must be 'fixed', 'random' or an index < {n_starts}, got {start!r}"
            )
        start_pose = self.world.starts[self.start_index]
        self._footprint_cells = self.world.footprint_cells(self.start_index)  # once, not per step
        # One child generator for the simulator's noise, drawn from np_random.
        episode_seed = int(self.np_random.integers(2**63))
        sim_rng = np.random.default_rng(episode_seed)
        self.sim.reset(start_pose, sim_rng)
        # The SLAM noise follows the episode's seed too (not the episodes before
        # it), so that one run of an evaluation replays alone.
        slam_seed = int(np.random.default_rng([episode_seed, 1]).integers(2**62))
        est = self.pose_source.reset(
            self.world,
            self.start_index,
            start_pose.copy(),
            self.sim.odom.copy(),
            self.sim.ranges,
            seed=slam_seed,
        )
        self._estimate = est
        self.actions, self.length, self._unreachable = 0, 0.0, 0
        self._prev_action[:] = 0.0
        self.trajectory = [self.sim.pose.copy()]
        self.estimates = [est.pose.copy()]
        self.reward_fn.reset(self._context(est, est, crashed=False), self.np_random)
        if self.frontiers is not None:
            self.frontiers.reset(self.world, self.start_index)
        obs = self._observe(est)
        return obs, self._info(est, crashed=False, collided=False)

    def step(self, action):
        if self._estimate is None:
            raise RuntimeError("call reset() before step()")
        action = np.clip(
            np.asarray(action, dtype=np.float32).reshape(2),
            self.action_space.low,
            self.action_space.high,
        )
        dist, collided = self.sim.step(action)
        lost = ""
        try:
            est = self.pose_source.update(self.sim.odom.copy(), self.sim.ranges)
        except PoseSourceLost as exc:
            # The episode is cut short (truncated, not terminal): it keeps the
            # last estimate for this step; the next reset starts a fresh map.
            lost, est = str(exc), self._estimate
        previous, self._estimate = self._estimate, est
        self.actions += 1
        self.length += dist
        self._prev_action[:] = action
        self.trajectory.append(self.sim.pose.copy())
        self.estimates.append(est.pose.copy())
        crashed = collided or float(self.sim.ranges.min()) <= self.cfg.crash_distance
        ctx = self._context(est, previous, crashed)
        reward = float(self.reward_fn(ctx))
        terminated = ctx.completed or crashed
        obs = self._observe(est)  # updates the frontier map and its cost
        explored = False
        if self.cfg.explored_stop:
            self._unreachable = self._unreachable + 1 if math.isinf(self.frontiers.cost) else 0
            explored = not terminated and self._unreachable >= self.cfg.explored_stop
            terminated = terminated or explored
        truncated = not terminated and (self.actions >= self.cfg.max_actions or bool(lost))
        info = self._info(est, crashed, collided)
        if self.cfg.explored_stop:
            info["explored"] = explored
        if lost:
            info["pose_source_lost"] = lost
        if terminated or truncated:
            # The contract's completeness of the final map, measured against the
            # world's footprint (equal to the estimate with known poses); the
            # estimate when the map is gone with its source.
            try:
                info["final_completeness"] = self.map_completeness()
            except PoseSourceLost:
                info["final_completeness"] = float(est.completeness)
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return render_rgb(
            self.world,
            self.pose_source.map(),
            np.array(self.trajectory),
            self.sim.pose,
            self.novelty_points(),
        )

    def close(self) -> None:
        self.pose_source.close()

    # -- helpers ----------------------------------------------------------------

    def _pose_source(
        self, given: PoseSource | Callable[[Simulator], PoseSource] | None
    ) -> PoseSource:
        """The source handed in (or built from this env's simulator by the
        callable handed in); known poses when none is and the config says truth."""
        if given is None:
            if self.cfg.pose_source != "truth":
                raise ConfigError(
                    f"pose source '{self.cfg.pose_source}' is not built into the env: hand it "
                    "in (pose_source=...; curiosity_mapper.wiring.make_env builds the RBPF one)"
                )
            return GroundTruthPoseSource(self.sim)
        if isinstance(given, PoseSource):
            return given
        return given(self.sim)

    def map_completeness(self) -> float:
        """Known cells of the pose source's map on the footprint / footprint cells."""
        if isinstance(self.pose_source, GroundTruthPoseSource):
            return float(self._estimate.completeness)
        return completeness_on(self.world, self.pose_source.map(), self.start_index)

    def novelty_points(self) -> np.ndarray | None:
        if isinstance(self.reward_fn, CuriosityReward):
            return self.reward_fn.buffer.points.copy()
        return None

    def save_png(self, path, title: str = "") -> None:
        """Picture of world, the robot's map, both trajectories and the novelty buffer."""
        est = self._estimate
        save_png(
            path,
            self.world,
            self.pose_source.map(),
            np.array(self.trajectory),
            np.array(self.estimates),
            self.novelty_points(),
            self.cfg.rewards.novelty_k,
            title
            or f"{self.world.name}: {self.actions} actions, {self.length:.1f} m, "
            f"completeness {100 * (est.completeness if est else 0):.1f} %",
        )

    def _context(self, est: PoseEstimate, previous: PoseEstimate, crashed: bool) -> RewardContext:
        return RewardContext(
            pose=est.pose,
            ranges=self.sim.ranges,
            completeness=est.completeness,
            previous_completeness=previous.completeness,
            entropy=est.entropy,
            previous_entropy=previous.entropy,
            map_cells=self._footprint_cells,
            completed=est.completeness >= self.cfg.completeness_goal,
            crashed=crashed,
        )

    def _observe(self, est: PoseEstimate) -> np.ndarray:
        o, at = self._obs, self._slices  # the layout of common/spec.py
        o[at["ranges"]] = self.sim.ranges
        x, y = np.clip(est.pose[:2], -POSE_LIMIT, POSE_LIMIT)
        o[at["pose_estimate"]] = (x, y, np.arctan2(np.sin(est.pose[2]), np.cos(est.pose[2])))
        o[at["previous_action"]] = self._prev_action
        o[at["remaining_map_fraction"]] = np.clip(1.0 - est.completeness, 0.0, 1.0)
        o[at["actions_left_fraction"]] = (
            self.cfg.max_actions - self.actions
        ) / self.cfg.max_actions
        t0 = time.perf_counter()
        if self.frontiers is not None:
            sectors, slopes, crop = self.frontiers.observe(
                est.pose, self.sim.ranges, self.sim.offsets, self.cfg.sim.lidar.max_range
            )
            if self.cfg.frontier_sectors:
                o[at["frontier_sectors"]] = sectors
            if self.cfg.frontier_field:
                o[at["frontier_field"]] = slopes
            if self.cfg.map_crop:
                o[at["map_crop"]] = crop
        # Part of a learned policy's decision that the policy call excludes.
        self.features_ms = 1000 * (time.perf_counter() - t0)
        return o.copy()

    def _info(self, est: PoseEstimate, crashed: bool, collided: bool) -> dict:
        return {
            "pose": self.sim.pose.copy(),
            "pose_estimate": est.pose.copy(),
            "odometry": self.sim.odom.copy(),
            "trajectory_length": self.length,
            "completeness": est.completeness,
            "entropy": est.entropy,
            "crashed": crashed,
            "collided": collided,
            "actions": self.actions,
            "start": self.start_index,
            "world": self.world.name,
            "processed": est.processed,
        }
