"""``monitor --foxglove``: a run, live in Foxglove.

A Foxglove WebSocket server (the Foxglove SDK's) fed from the run's Zenoh
telemetry: it only subscribes and asks, never publishes on the run's keys.
Per actor ``A`` (selectable in Foxglove's topic list):

- ``/A/scan`` (LaserScan in ``A/base_link``), ``/A/tf`` (``map -> A/base_link``
  at the pose estimate), ``/A/pose`` and ``/A/ground_truth`` (PoseInFrame),
  ``/A/path`` (the estimated path of the current episode, PosesInFrame), from
  the actors' state messages (``actor --state-every``);
- ``/A/map`` (Grid, ROS occupancy): the actor's SLAM map, asked of its SLAM
  service every ``--map-every`` seconds (actors with in-process poses have no
  service to ask);
- ``/A/status``, ``/episodes`` and ``/learner/status`` (JSON): the telemetry
  the terminal dashboard shows, losses and the episode curve included.

Timestamps are wall-clock (it is live).
"""

from __future__ import annotations

import json
import logging
import socket
import threading
import time

import numpy as np

from curiosity_mapper.actors.recording import (
    grid_message,
    occupancy_cells,
    pose_message,
    scan_message,
    transform_message,
)
from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import CodecError, decode, encode
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.occupancy import OccupancyGrid

log = logging.getLogger("live")
PATH_KEPT = 2000  # estimated poses per actor per episode


def check_port(host: str, port: int) -> None:
    """A clear error for a port in use, before the server takes it."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as exc:
            raise ConfigError(
                f"monitor --foxglove: cannot listen on {host}:{port}: {exc.strerror}"
            ) from exc


class LiveView:
    """Zenoh samples in, Foxglove channels out (one set per actor, made on
    first sight)."""

    def __init__(self, context) -> None:
        import foxglove

        self.foxglove, self.ctx = foxglove, context
        self._channels: dict[str, object] = {}
        self._paths: dict[str, tuple[int, list]] = {}
        self.slam: dict[str, dict] = {}  # actor -> its status's slam info
        self.messages = 0
        self._lock = threading.Lock()

    def _channel(self, topic: str, kind: str):
        from foxglove import channels

        with self._lock:
            ch = self._channels.get(topic)
            if ch is None:
                if kind == "json":
                    ch = self.foxglove.Channel(topic, message_encoding="json", context=self.ctx)
                else:
                    ch = getattr(channels, f"{kind}Channel")(topic, context=self.ctx)
                self._channels[topic] = ch
            return ch

    def on_sample(self, key: str, payload: bytes) -> None:
        try:
            msg = decode(payload, expect=("status", "episode", "state"))
        except CodecError:
            return
        self.messages += 1
        if msg.kind == "state":
            self._state(msg)
        elif msg.kind == "episode":
            self._channel("/episodes", "json").log(_plain(msg.fields))
        elif msg["role"] == "learner":
            self._channel("/learner/status", "json").log(_plain(msg["stats"]))
        elif msg["role"] == "actor":
            self.slam[msg["id"]] = dict(msg["stats"].get("slam") or {})
            self._channel(f"/{msg['id']}/status", "json").log(_plain(msg["stats"]))

    def _state(self, msg) -> None:
        from foxglove.messages import (
            FrameTransforms,
            PoseInFrame,
            PosesInFrame,
        )

        actor = msg["actor"]
        est, truth, ranges = msg["pose_estimate"], msg["pose"], msg["ranges"]
        base = f"{actor}/base_link"
        x, y, th = (float(v) for v in est)
        self._channel(f"/{actor}/tf", "FrameTransforms").log(
            FrameTransforms(transforms=[transform_message("map", base, x, y, th)])
        )
        self._channel(f"/{actor}/scan", "LaserScan").log(scan_message(ranges, base))
        self._channel(f"/{actor}/pose", "PoseInFrame").log(
            PoseInFrame(frame_id="map", pose=pose_message(x, y, th))
        )
        self._channel(f"/{actor}/ground_truth", "PoseInFrame").log(
            PoseInFrame(frame_id="map", pose=pose_message(*(float(v) for v in truth)))
        )
        episode, path = self._paths.get(actor, (-1, []))
        if episode != msg["episode"]:
            episode, path = msg["episode"], []
        path = (path + [pose_message(x, y, th)])[-PATH_KEPT:]
        self._paths[actor] = (episode, path)
        self._channel(f"/{actor}/path", "PosesInFrame").log(
            PosesInFrame(frame_id="map", poses=path)
        )

    def on_map(self, actor: str, fields: dict) -> None:
        grid = OccupancyGrid(fields["hits"].shape, fields["resolution"], tuple(fields["origin"]))
        grid.hits[:] = fields["hits"]
        grid.visits[:] = fields["visits"]
        self._channel(f"/{actor}/map", "Grid").log(
            grid_message(occupancy_cells(grid), grid.resolution, grid.origin, None)
        )


def _plain(value):
    """JSON-ready: numpy arrays and scalars as lists and numbers."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def serve_foxglove(zopts, host: str, port: int, map_every: float, stop: threading.Event) -> None:
    """Until ``stop``: the Foxglove server on ``host:port``, fed from the run."""
    import foxglove

    from curiosity_mapper.common.transport import open_session

    check_port(host, port)
    ctx = foxglove.Context()
    server = foxglove.start_server(name="curiosity-mapper", host=host, port=port, context=ctx)
    view = LiveView(ctx)
    ns = zopts.namespace
    log.info("Foxglove live view on ws://%s:%d (namespace %s)", host, server.port, ns)
    with open_session(zopts, stop=stop) as session:
        subs = [
            session.declare_subscriber(
                k, lambda s: view.on_sample(str(s.key_expr), s.payload.to_bytes())
            )
            for k in keys.live_keys(ns)
        ]
        last_maps = 0.0
        while not stop.wait(0.2):
            if time.monotonic() - last_maps >= map_every:
                last_maps = time.monotonic()
                for actor, slam in list(view.slam.items()):
                    if slam.get("mode") != "remote" or not slam.get("service"):
                        continue
                    replies = session.get(
                        keys.slam_rpc(ns, slam["service"]),
                        payload=encode("slam.map", session=slam["session"]),
                        timeout=5.0,
                    )
                    for reply in replies:
                        if reply.ok is None:
                            continue
                        try:
                            view.on_map(
                                actor, decode(reply.ok.payload.to_bytes(), "slam.map_reply").fields
                            )
                        except CodecError as exc:
                            log.warning("bad map from %s: %s", slam["service"], exc)
        for sub in subs:
            sub.undeclare()
    server.stop()


def advertised(doc: str) -> list[dict]:
    """The channels of a Foxglove 'advertise' message (for tests and tools)."""
    msg = json.loads(doc)
    return msg["channels"] if msg.get("op") == "advertise" else []
