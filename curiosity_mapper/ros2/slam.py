"""``ros2 slam``: the project's RBPF as a ROS 2 SLAM node.

Subscribes ``/scan`` (any beam count: each scan is resampled to the filter's
beams; +inf is no return, NaN and zero are skipped) and ``/odom``; each scan
is paired with the odometry reading nearest its stamp. Publishes ``/map``
(transient local: a late ``ros2 topic echo /map`` or RViz gets the last one)
and the ``map -> odom`` transform on ``/tf``, stamped with the scan's time.
The map frame is the robot's pose at the first scan; the grid is a square of
``map_size`` metres around it.
"""

from __future__ import annotations

import bisect
import collections
import contextlib
import queue
import threading
from dataclasses import dataclass

import numpy as np

from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.ros2 import graph, messages
from curiosity_mapper.ros2.node import Node
from curiosity_mapper.slam_service.rbpf import RBPF, MapSpec, RbpfConfig

ODOM_HISTORY = 200  # readings kept for pairing scans with odometry
ODOM_GAP_NS = 500_000_000  # a scan further than this from every reading is not used


@dataclass
class SlamNodeConfig:
    """The SLAM node."""

    particles: int = param(30, "RBPF particles (the paper's 80 needs a fast core at 10 scans/s)")
    resolution: float = param(0.05, "map cell size, m")
    map_size: float = param(24.0, "side of the square map around the first pose, m")
    update_distance: float = param(0.05, "process a scan after this much travel, m")
    update_angle: float = param(0.05, "... or this much turning, rad")
    beams: int = param(80, "scans are resampled to this many beams over 360 deg")
    max_range: float = param(10.0, "beams are used up to this range (or the scan's range_max), m")
    map_period: float = param(1.0, "publish /map at most once per this many seconds")
    seed: int = param(0, "seed of the filter's sampling")
    node_name: str = param("curiosity_slam", "the ROS node name")

    def __post_init__(self) -> None:
        if not (self.resolution > 0 and self.map_size > 10 * self.resolution):
            raise ConfigError("ros2 slam: need --resolution > 0 and --map-size > 10 cells")
        if self.particles < 1 or self.beams < 8 or self.map_period <= 0:
            raise ConfigError("ros2 slam: need --particles >= 1, --beams >= 8, --map-period > 0")


class SlamNode:
    def __init__(self, cfg: SlamNodeConfig, node: Node) -> None:
        self.cfg, self.node = cfg, node
        self.filter: RBPF | None = None
        self.scans: queue.Queue = queue.Queue(maxsize=2)
        self._odom_lock = threading.Lock()
        self._odom_t: collections.deque = collections.deque(maxlen=ODOM_HISTORY)
        self._odom_pose: collections.deque = collections.deque(maxlen=ODOM_HISTORY)
        self.last_map_ns = None
        self.skipped = 0  # scans dropped because the filter was busy
        self.pub_map = node.publisher("/map", messages.OCCUPANCY_GRID, graph.LATCHED_QOS)
        self.pub_tf = node.publisher("/tf", messages.TF_MESSAGE, graph.QoS(depth=100))
        node.subscribe("/scan", messages.LASER_SCAN, self._on_scan, graph.SENSOR_QOS)
        node.subscribe("/odom", messages.ODOMETRY, self._on_odom)

    # -- zenoh threads -------------------------------------------------------------

    def _on_scan(self, msg) -> None:
        try:
            self.scans.put_nowait(msg)
        except queue.Full:  # keep the newest: drop the oldest waiting scan
            self.skipped += 1
            with contextlib.suppress(queue.Empty):
                self.scans.get_nowait()
            self.scans.put_nowait(msg)

    def _on_odom(self, msg) -> None:
        t = messages.nanoseconds(msg.header.stamp)
        pose = messages.pose_of(msg.pose.pose)
        if not np.isfinite(pose).all():
            self.node.problem("/odom: a non-finite pose (ignored)")
            return
        with self._odom_lock:
            if self._odom_t and t < self._odom_t[-1]:  # time went back: a restarted robot
                self._odom_t.clear()
                self._odom_pose.clear()
            self._odom_t.append(t)
            self._odom_pose.append(pose)

    # -- the filter ------------------------------------------------------------------

    def odometry_at(self, t_ns: int) -> np.ndarray | None:
        """The odometry reading nearest ``t_ns``; None when none is within
        ``ODOM_GAP_NS`` of it (before the first, or a scan of another clock)."""
        with self._odom_lock:
            if not self._odom_t:
                return None
            i = bisect.bisect_left(self._odom_t, t_ns)
            near = [j for j in (i - 1, i) if 0 <= j < len(self._odom_t)]
            j = min(near, key=lambda k: abs(self._odom_t[k] - t_ns))
            if abs(self._odom_t[j] - t_ns) > ODOM_GAP_NS:
                return None
            return self._odom_pose[j].copy()

    def _start(self, scan, odom: np.ndarray, ranges: np.ndarray) -> None:
        c = self.cfg
        reach = min(c.max_range, float(scan.range_max))
        rbpf = RbpfConfig(
            particles=c.particles,
            linear_update=c.update_distance,
            angular_update=c.update_angle,
            max_range=reach,
            usable_range=reach,
            beams=c.beams,
        )
        n = int(round(c.map_size / c.resolution))
        half = n * c.resolution / 2
        spec = MapSpec((n, n), c.resolution, (-half, -half), complete_cells=n * n)
        self.filter = RBPF(rbpf, spec, seed=c.seed)
        self.filter.start(np.zeros(3), odom, ranges)
        self.node.log.info(
            "mapping %d x %d cells of %g m with %d particles, beams to %g m",
            n, n, c.resolution, c.particles, reach,
        )  # fmt: skip

    def handle(self, scan) -> None:
        reach = self.filter.cfg.max_range if self.filter else self.cfg.max_range
        ranges, invalid = messages.resample_scan(scan, self.cfg.beams, reach)
        if invalid:
            self.node.problem("/scan: beams with NaN, -inf or zero readings (those skipped)")
        if np.isnan(ranges).all():
            self.node.problem("/scan: no usable beam (scan skipped)")
            return
        t = messages.nanoseconds(scan.header.stamp)
        odom = self.odometry_at(t)
        if odom is None:
            self.node.problem("/scan: no /odom within 0.5 s of its stamp (scan skipped)")
            return
        if self.filter is None:
            self._start(scan, odom, ranges)
            processed = True
        else:
            processed = self.filter.update(odom, ranges).processed
        best = self.filter.poses[self.filter.best_index()]
        map_to_odom = messages.chain(best, messages.inverse(odom))
        self.pub_tf.publish(messages.transforms(t, [("map", "odom", map_to_odom)]))
        due = self.last_map_ns is None or t - self.last_map_ns >= self.cfg.map_period * 1e9
        if processed and due:
            self.last_map_ns = t
            self.pub_map.publish(messages.occupancy_msg(t, "map", self.filter.best_map()))

    def run(self, stop: threading.Event) -> None:
        while not stop.is_set():
            try:
                scan = self.scans.get(timeout=0.2)
            except queue.Empty:
                continue
            try:
                self.handle(scan)
            except messages.MessageError as exc:
                self.node.problem(f"/scan: {exc} (skipped)")
        if self.skipped:
            self.node.log.info("%d scans skipped while the filter was busy", self.skipped)


def main(cfg: SlamNodeConfig, endpoint: str, stop: threading.Event) -> None:
    with Node(cfg.node_name, endpoint) as node:
        SlamNode(cfg, node).run(stop)
