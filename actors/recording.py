"""Episodes recorded as MCAP, the way roboticists keep runs.

One file per episode, written with the Foxglove SDK (``foxglove-sdk``): its
built-in schemas are what Foxglove's 3D, map and plot panels read without a
converter, and the same library serves the live view. Every message is
stamped in simulated time (actions x the control period, from 0):

========================= ===================== ==================================
topic                     schema                what
========================= ===================== ==================================
``/world``                foxglove.Grid         the floor plan, once (0 free, 100 wall)
``/scan``                 foxglove.LaserScan    the scan, in ``base_link``
``/tf``                   foxglove.FrameTransforms ``map -> odom`` (SLAM) and
                                                ``odom -> base_link`` (odometry)
``/ground_truth``         foxglove.PoseInFrame  the true pose, in ``map``
``/map``                  foxglove.Grid         the pose source's map (ROS occupancy:
                                                -1 unknown, 0-100), every
                                                ``map_every`` actions and at the end
``/particles``            foxglove.PosesInFrame the RBPF's particles (in-process only)
``/novelty``              foxglove.SceneUpdate  the novelty buffer, as spheres
``/goal``                 foxglove.PoseInFrame  the frontier goal, when frontier drives
``/step``                 JSON                  action, reward, completeness, entropy
========================= ===================== ==================================

A recording never stops an episode: the first error is logged, the recorder
turns itself off, and the episode goes on.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
from pathlib import Path

import numpy as np

from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.interfaces import PoseSourceLost

log = logging.getLogger("record")

TOPICS = (
    "/world", "/scan", "/tf", "/ground_truth", "/map", "/particles", "/novelty", "/goal", "/step",
)  # fmt: skip
STEP_SCHEMA = {
    "type": "object",
    "properties": {
        k: {"type": "number"}
        for k in ("action_v", "action_w", "reward", "completeness", "entropy", "actions")
    }
    | {"crashed": {"type": "boolean"}, "world": {"type": "string"}},
}


def check_folder(folder: str | Path) -> Path:
    """The recording folder, made and proven writable, or a clear error."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"cannot record into {folder}: {exc.strerror or exc}") from exc
    return folder


def occupancy_cells(grid) -> np.ndarray:
    """ROS occupancy of an OccupancyGrid: -1 unknown, else round(100 hits/visits)."""
    visits = grid.visits
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(visits > 0, np.rint(100.0 * grid.hits / np.maximum(visits, 1)), -1)
    return p.astype(np.int8)


def _stamp(seconds: float):
    from foxglove.messages import Timestamp

    sec = int(seconds)
    return Timestamp(sec, int(round((seconds - sec) * 1e9)))


def pose_message(x: float, y: float, theta: float):
    from foxglove.messages import Pose, Quaternion, Vector3

    return Pose(
        position=Vector3(x=float(x), y=float(y), z=0.0),
        orientation=Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2)),
    )


def grid_message(cells: np.ndarray, resolution: float, origin, stamp, frame: str = "map"):
    from foxglove.messages import Grid, PackedElementField, PackedElementFieldNumericType, Vector2

    h, w = cells.shape
    return Grid(
        timestamp=stamp,
        frame_id=frame,
        pose=pose_message(origin[0], origin[1], 0.0),
        column_count=w,
        cell_size=Vector2(x=resolution, y=resolution),
        row_stride=w,
        cell_stride=1,
        fields=[
            PackedElementField(name="occupancy", offset=0, type=PackedElementFieldNumericType.Int8)
        ],
        data=np.ascontiguousarray(cells, dtype=np.int8).tobytes(),
    )


def scan_message(ranges, frame: str, stamp=None):
    """A LaserScan of our 360-degree scanner (beam 0 straight ahead, CCW)."""
    from foxglove.messages import LaserScan

    n = len(ranges)
    return LaserScan(
        timestamp=stamp,
        frame_id=frame,
        pose=pose_message(0.0, 0.0, 0.0),
        start_angle=0.0,
        end_angle=2 * math.pi * (n - 1) / n,
        ranges=[float(r) for r in ranges],
    )


def transform_message(parent: str, child: str, x: float, y: float, th: float, stamp=None):
    """A planar FrameTransform ``parent -> child``."""
    from foxglove.messages import FrameTransform, Quaternion, Vector3

    return FrameTransform(
        timestamp=stamp,
        parent_frame_id=parent,
        child_frame_id=child,
        translation=Vector3(x=float(x), y=float(y), z=0.0),
        rotation=Quaternion(x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2)),
    )


def _compose_inverse(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """a * b^-1 for 2-D poses (x, y, theta): map->odom from map->base, odom->base."""
    th = a[2] - b[2]
    c, s = math.cos(th), math.sin(th)
    return a[0] - (c * b[0] - s * b[1]), a[1] - (s * b[0] + c * b[1]), th


class EpisodeRecorder:
    """Writes the episodes of one env to ``folder`` (``path`` for one file)."""

    def __init__(
        self,
        folder: str | Path | None = None,
        label: str = "episode",
        map_every: int = 10,
        path: str | Path | None = None,
    ) -> None:
        if (folder is None) == (path is None):
            raise ConfigError("record into a folder or one file, not both")
        self.folder = check_folder(folder) if folder is not None else None
        self.path = Path(path) if path is not None else None
        if self.path is not None:
            check_folder(self.path.parent)
        self.label, self.map_every = label, max(1, map_every)
        self.files: list[Path] = []
        self.failed = ""
        self.skipped = 0  # map messages lost to an unreachable pose source
        self._writer = None
        self._episode = 0

    # -- the episode ------------------------------------------------------------

    def start(self, env) -> None:
        """A new file for the episode ``env`` was just reset into."""
        self._guard(self._start, env)

    def step(self, env, action, reward: float, info: dict, goal=None) -> None:
        self._guard(self._step, env, action, reward, info, goal)

    def finish(self, env) -> None:
        self._guard(self._finish, env)

    def close(self) -> None:
        if self._writer is not None:
            with contextlib.suppress(Exception):  # never let a recording stop a run
                self._writer.close()
            self._writer = None

    def _guard(self, method, *args) -> None:
        if self.failed:
            return
        try:
            method(*args)
        except Exception as exc:  # noqa: BLE001 - never let a recording stop a run
            self.failed = f"{type(exc).__name__}: {exc}"
            log.warning("recording stopped (the episode goes on): %s", self.failed)
            self.close()

    def _start(self, env) -> None:
        import foxglove
        from foxglove import channels

        self.close()
        self._episode += 1
        if self.path is not None:
            path = self.path
        else:
            path = self.folder / f"{self.label}_{env.world.name}_{self._episode:04d}.mcap"
        ctx = self._ctx = foxglove.Context()  # held: a dropped context closes its channels
        self._writer = foxglove.open_mcap(path, allow_overwrite=True, context=ctx)
        self.files.append(path)
        self._ch = {
            "/world": channels.GridChannel("/world", context=ctx),
            "/scan": channels.LaserScanChannel("/scan", context=ctx),
            "/tf": channels.FrameTransformsChannel("/tf", context=ctx),
            "/ground_truth": channels.PoseInFrameChannel("/ground_truth", context=ctx),
            "/map": channels.GridChannel("/map", context=ctx),
            "/particles": channels.PosesInFrameChannel("/particles", context=ctx),
            "/novelty": channels.SceneUpdateChannel("/novelty", context=ctx),
            "/goal": channels.PoseInFrameChannel("/goal", context=ctx),
            "/step": foxglove.Channel(
                "/step",
                schema=foxglove.Schema(
                    name="curiosity_mapper.Step",
                    encoding="jsonschema",
                    data=json.dumps(STEP_SCHEMA).encode(),
                ),
                message_encoding="json",
                context=ctx,
            ),
        }
        world = env.world
        plan = world.cells.astype(np.int8)  # the map_server convention already
        self._log("/world", grid_message(plan, world.resolution, world.origin, _stamp(0.0)), 0.0)
        self._state(env, 0.0)
        self._map(env, 0.0)

    def _step(self, env, action, reward, info, goal) -> None:
        t = env.actions * env.cfg.sim.robot.control_period
        self._state(env, t)
        if goal is not None:
            from foxglove.messages import PoseInFrame

            msg = PoseInFrame(timestamp=_stamp(t), frame_id="map", pose=pose_message(*goal, 0.0))
            self._log("/goal", msg, t)
        self._ch["/step"].log(
            {
                "action_v": float(action[0]),
                "action_w": float(action[1]),
                "reward": float(reward),
                "completeness": float(info["completeness"]),
                "entropy": float(info["entropy"]),
                "actions": int(info["actions"]),
                "crashed": bool(info["crashed"]),
                "world": str(info["world"]),
            },
            log_time=int(t * 1e9),
        )
        if env.actions % self.map_every == 0:
            self._map(env, t)

    def _finish(self, env) -> None:
        t = env.actions * env.cfg.sim.robot.control_period
        self._map(env, t)
        self.close()

    # -- messages ---------------------------------------------------------------

    def _log(self, topic: str, msg, t: float) -> None:
        self._ch[topic].log(msg, log_time=int(t * 1e9))

    def _state(self, env, t: float) -> None:
        from foxglove.messages import (
            Color,
            FrameTransforms,
            PoseInFrame,
            PosesInFrame,
            SceneEntity,
            SceneUpdate,
            SpherePrimitive,
            Vector3,
        )

        stamp = _stamp(t)
        self._log("/scan", scan_message(env.sim.ranges, "base_link", stamp), t)
        est, odom = np.asarray(env.estimates[-1]), np.asarray(env.sim.odom)
        mo = _compose_inverse(est, odom)
        self._log(
            "/tf",
            FrameTransforms(
                transforms=[
                    transform_message("map", "odom", *mo, stamp),
                    transform_message("odom", "base_link", *odom, stamp),
                ]
            ),
            t,
        )
        truth = env.sim.pose
        self._log(
            "/ground_truth",
            PoseInFrame(timestamp=stamp, frame_id="map", pose=pose_message(*truth)),
            t,
        )
        particles = env.pose_source.particles()
        if particles is not None:
            poses = [pose_message(*p) for p in particles]
            self._log("/particles", PosesInFrame(timestamp=stamp, frame_id="map", poses=poses), t)
        points = env.novelty_points()
        if points is not None:
            size = Vector3(x=0.2, y=0.2, z=0.2)
            color = Color(r=1.0, g=0.6, b=0.0, a=0.9)
            spheres = [SpherePrimitive(pose=pose_message(p[0], p[1], 0.0), size=size, color=color)
                       for p in points]  # fmt: skip
            entity = SceneEntity(timestamp=stamp, frame_id="map", id="novelty", spheres=spheres)
            self._log("/novelty", SceneUpdate(entities=[entity]), t)

    def _map(self, env, t: float) -> None:
        try:
            grid = env.pose_source.map()
        except PoseSourceLost as exc:  # a SLAM service cut off or restarting: skip
            self.skipped += 1  # this map, record on (the env decides the episode)
            log.warning("recording: %s; map skipped", exc)
            return
        self._log(
            "/map", grid_message(occupancy_cells(grid), grid.resolution, grid.origin, _stamp(t)), t
        )


def layout() -> str:
    """The Foxglove layout for these topics (``deploy/foxglove/layout.json``):
    a 3D panel (map, scan, particles, true pose, novelty, goal; fixed frame
    ``map``) beside plots of completeness and the action."""
    import foxglove.layouts as fl

    topics = {
        "/map": fl.BaseRendererGridTopicSettings(
            visible=True, color_mode="gradient", min_value=-1, max_value=100
        ),
        "/world": fl.BaseRendererGridTopicSettings(visible=False),
        "/scan": fl.BaseRendererLaserScanTopicSettings(visible=True, point_size=4),
        "/particles": fl.BaseRendererPosesTopicSettings(visible=True, type="arrow"),
        "/ground_truth": fl.BaseRendererPoseTopicSettings(visible=True, type="arrow"),
        "/novelty": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
        "/goal": fl.BaseRendererPoseTopicSettings(visible=True, type="axis"),
    }
    scene = fl.ThreeDeePanel(
        title="map, scan, particles, path",
        config=fl.ThreeDeeConfig(topics=topics, fixed_frame="map", follow_tf="base_link"),
    )
    plots = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(
                content=fl.PlotPanel(
                    title="completeness",
                    config=fl.PlotConfig(paths=[fl.PlotSeries(value="/step.completeness")]),
                )
            ),
            fl.SplitItem(
                content=fl.PlotPanel(
                    title="action",
                    config=fl.PlotConfig(
                        paths=[
                            fl.PlotSeries(value="/step.action_v", label="v"),
                            fl.PlotSeries(value="/step.action_w", label="w"),
                        ]
                    ),
                )
            ),
        ],
    )
    content = fl.SplitContainer(
        direction="row",
        items=[fl.SplitItem(proportion=2, content=scene), fl.SplitItem(content=plots)],
    )
    return json.dumps(json.loads(fl.Layout(content=content).to_json()), indent=1) + "\n"
