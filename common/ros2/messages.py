"""ROS 2 messages as CDR bytes (rosbags' Jazzy typestore) and as the project's arrays.

rosbags serializes byte for byte as Fast-CDR does in rmw_zenoh (XCDR1, the
4-byte little-endian encapsulation header first), and gives each type its
RIHS01 hash. Poses here are the project's ``(x, y, theta)`` arrays; scans are
resampled to the project's beam layout (``n`` beams evenly over 360 deg, beam 0
straight ahead); maps convert to and from :class:`~common.occupancy.OccupancyGrid`.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from rosbags.typesys import Stores, get_typestore

from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.common.raycast import beam_offsets

LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
CLOCK = "rosgraph_msgs/msg/Clock"
UNKNOWN_CELL = -1


class MessageError(ConfigError):
    """A payload that does not decode as the message type its key names."""


@functools.cache
def typestore():
    return get_typestore(Stores.ROS2_JAZZY)


def dds_type_name(msgtype: str) -> str:
    """``sensor_msgs/msg/LaserScan`` -> ``sensor_msgs::msg::dds_::LaserScan_``."""
    pkg, kind, name = msgtype.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


@functools.cache
def type_hash(msgtype: str) -> str:
    """The type's ``RIHS01_<sha256>`` (Jazzy definitions)."""
    return typestore().hash_rihs01(msgtype)


def serialize(msg) -> bytes:
    return bytes(typestore().serialize_cdr(msg, msg.__msgtype__))


def deserialize(data: bytes, msgtype: str):
    """The message, or :class:`MessageError` saying why not."""
    data = bytes(data)
    if data[:2] not in (b"\x00\x01", b"\x00\x00") or len(data) < 4:
        raise MessageError(f"{msgtype}: not a CDR payload (header {data[:4].hex() or 'empty'})")
    try:
        return typestore().deserialize_cdr(data, msgtype)
    except Exception as exc:  # rosbags raises assorted errors on truncated data
        raise MessageError(f"{msgtype}: malformed CDR ({type(exc).__name__}: {exc})") from exc


def _t(name: str):
    return typestore().types[name]


def stamp(t_ns: int):
    return _t("builtin_interfaces/msg/Time")(sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9))


def nanoseconds(time_msg) -> int:
    return int(time_msg.sec) * 10**9 + int(time_msg.nanosec)


def header(t_ns: int, frame: str):
    return _t("std_msgs/msg/Header")(stamp=stamp(t_ns), frame_id=frame)


def _pose_msg(pose):
    x, y, th = (float(v) for v in pose)
    point = _t("geometry_msgs/msg/Point")(x=x, y=y, z=0.0)
    q = _t("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2))
    return _t("geometry_msgs/msg/Pose")(position=point, orientation=q)


def yaw(q) -> float:
    """Heading of a quaternion (rotation about z; roll and pitch ignored)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _vector(x: float = 0.0, y: float = 0.0, z: float = 0.0):
    return _t("geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=float(z))


def twist(v: float, w: float):
    return _t(TWIST)(linear=_vector(v), angular=_vector(z=w))


def twist_stamped(t_ns: int, frame: str, v: float, w: float):
    return _t(TWIST_STAMPED)(header=header(t_ns, frame), twist=twist(v, w))


def velocity(msg) -> tuple[float, float]:
    """(forward, turn) of a Twist or TwistStamped."""
    t = msg.twist if msg.__msgtype__ == TWIST_STAMPED else msg
    return float(t.linear.x), float(t.angular.z)


def clock(t_ns: int):
    return _t(CLOCK)(clock=stamp(t_ns))


def odometry(t_ns: int, pose, v: float, w: float, frame="odom", child="base_link"):
    pwc = _t("geometry_msgs/msg/PoseWithCovariance")(
        pose=_pose_msg(pose), covariance=np.zeros(36, np.float64)
    )
    twc = _t("geometry_msgs/msg/TwistWithCovariance")(
        twist=twist(v, w), covariance=np.zeros(36, np.float64)
    )
    return _t(ODOMETRY)(header=header(t_ns, frame), child_frame_id=child, pose=pwc, twist=twc)


def pose_of(pose_msg) -> np.ndarray:
    """(x, y, theta) of a geometry_msgs Pose."""
    p = pose_msg.position
    return np.array([p.x, p.y, yaw(pose_msg.orientation)])


def transforms(t_ns: int, pairs: list[tuple[str, str, np.ndarray]]):
    """A TFMessage of (parent, child, pose of child in parent) transforms."""
    out = []
    for parent, child, pose in pairs:
        p = _pose_msg(pose)
        tr = _t("geometry_msgs/msg/Transform")(
            translation=_vector(p.position.x, p.position.y), rotation=p.orientation
        )
        out.append(
            _t("geometry_msgs/msg/TransformStamped")(
                header=header(t_ns, parent), child_frame_id=child, transform=tr
            )
        )
    return _t(TF_MESSAGE)(transforms=out)


def transform_pose(tf) -> np.ndarray:
    """(x, y, theta) of a TransformStamped's child in its parent frame."""
    t = tf.transform
    return np.array([t.translation.x, t.translation.y, yaw(t.rotation)])


def laser_scan(t_ns: int, frame: str, ranges, range_min: float, range_max: float, period: float):
    """A 360 deg scan in the project's layout: beam 0 ahead, counter-clockwise."""
    n = len(ranges)
    step = 2 * math.pi / n
    return _t(LASER_SCAN)(
        header=header(t_ns, frame),
        angle_min=0.0,
        angle_max=float((n - 1) * step),
        angle_increment=float(step),
        time_increment=0.0,
        scan_time=float(period),
        range_min=float(range_min),
        range_max=float(range_max),
        ranges=np.asarray(ranges, dtype=np.float32),
        intensities=np.zeros(0, np.float32),
    )


def resample_scan(msg, beams: int, max_range: float) -> tuple[np.ndarray, int]:
    """(ranges, invalid) of a LaserScan on ``beams`` beams of the project's layout.

    Each beam takes the reading nearest its angle. No return (+inf, or beyond
    the scan's range_max) reads ``max_range``; NaN, -inf, zero and readings
    below range_min, and beams outside the scan's field of view, are NaN
    (skipped by the mapping). ``invalid`` counts the scan's readings that
    were neither a range nor +inf."""
    raw = np.asarray(msg.ranges, dtype=np.float64)
    if raw.size == 0 or not msg.angle_increment or not math.isfinite(msg.angle_increment):
        raise MessageError(f"LaserScan: {raw.size} beams, angle_increment {msg.angle_increment}")
    no_return = (raw == np.inf) | (np.isfinite(raw) & (raw > msg.range_max))
    valid = np.isfinite(raw) & (raw >= max(msg.range_min, 1e-6)) & (raw <= msg.range_max)
    clean = np.where(valid, np.minimum(raw, max_range), np.nan)
    clean[no_return] = max_range
    inc = float(msg.angle_increment)
    rel = (beam_offsets(beams) - float(msg.angle_min)) * np.sign(inc)
    index = np.rint(np.mod(rel, 2 * math.pi) / abs(inc)).astype(np.int64)
    index[index == round(2 * math.pi / abs(inc))] = 0  # a full turn: the first beam again
    inside = index < raw.size
    out = np.full(beams, np.nan)
    out[inside] = clean[index[inside]]
    return out, int((~valid & ~no_return).sum())


def occupancy_msg(t_ns: int, frame: str, grid: OccupancyGrid):
    """nav_msgs/OccupancyGrid of a grid: -1 unknown, else 100 x hits / visits."""
    visits = grid.visits
    with np.errstate(divide="ignore", invalid="ignore"):
        occ = np.rint(100.0 * grid.hits / np.maximum(visits, 1))
    data = np.where(visits > 0, occ, UNKNOWN_CELL).astype(np.int8)
    h, w = data.shape
    info = _t("nav_msgs/msg/MapMetaData")(
        map_load_time=stamp(t_ns),
        resolution=float(grid.resolution),
        width=w,
        height=h,
        origin=_pose_msg((grid.origin[0], grid.origin[1], 0.0)),
    )
    return _t(OCCUPANCY_GRID)(header=header(t_ns, frame), info=info, data=data.reshape(-1))


def grid_of(msg, occupied_threshold: float = 0.6) -> OccupancyGrid:
    """The project's grid of a nav_msgs/OccupancyGrid: a cell of value p in 0..100
    counts as p hits in 100 visits (hits/visits is its occupancy); -1 is unknown."""
    info = msg.info
    h, w = int(info.height), int(info.width)
    data = np.asarray(msg.data, dtype=np.int16)
    if data.size != h * w or h == 0 or w == 0:
        raise MessageError(f"OccupancyGrid: {data.size} cells for {w} x {h}")
    if abs(yaw(info.origin.orientation)) > 1e-6:
        raise MessageError("OccupancyGrid: rotated map origins are not supported")
    grid = OccupancyGrid(
        (h, w), info.resolution, (info.origin.position.x, info.origin.position.y),
        occupied_threshold=occupied_threshold,
    )  # fmt: skip
    cells = data.reshape(h, w)
    known = cells >= 0
    grid.visits[known] = 100
    grid.hits[known] = np.minimum(cells[known], 100)
    grid.recompute_stats()
    return grid


def chain(a, b) -> np.ndarray:
    """Pose ``b`` (given in frame ``a``) in ``a``'s parent frame: a (+) b."""
    c, s = math.cos(a[2]), math.sin(a[2])
    th = a[2] + b[2]
    return np.array(
        [
            a[0] + c * b[0] - s * b[1],
            a[1] + s * b[0] + c * b[1],
            math.atan2(math.sin(th), math.cos(th)),
        ]
    )


def inverse(p) -> np.ndarray:
    """The pose of the parent frame in ``p``'s frame."""
    c, s = math.cos(p[2]), math.sin(p[2])
    return np.array([-c * p[0] - s * p[1], s * p[0] - c * p[1], -p[2]])
