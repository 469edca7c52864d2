"""rmw_zenoh's graph vocabulary: data keys, liveliness tokens, QoS, GIDs, attachments.

Everything here is fixed by rmw_zenoh (Jazzy >= 0.2.4, Kilted, Rolling);
``docs/howto/ros2.md`` cites the upstream files. A ROS 2 node built on Zenoh
alone is seen by ``ros2 node list`` / ``ros2 topic list`` through its
liveliness tokens and gets data through keys of the form::

    <domain>/<topic without its leading '/'>/<pkg>::msg::dds_::<Name>_/RIHS01_<sha256>

Each sample carries a 33-byte attachment: sequence number (int64 LE, 1, 2, 3
... per publisher), source timestamp (int64 LE, ns since the epoch), 0x10 and
the publisher's 16-byte GID (xxh3-128 of its token, low then high 64 bits,
little-endian).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import xxhash

from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.ros2.messages import dds_type_name, type_hash

ADMIN = "@ros2_lv"
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
ENDPOINT_KINDS = ("MP", "MS", "SS", "SC")
INFINITE_S, INFINITE_NS = 9223372036, 854775807  # rmw's "infinite" duration
# rmw enum values (rmw/types.h)
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2
AUTOMATIC = 1
GID_SIZE = 16
ATTACHMENT_SIZE = 8 + 8 + 1 + GID_SIZE
_KEYED_FIELDS = (b"sequence_number", b"source_timestamp", b"source_gid")


class GraphError(ConfigError):
    """A token, QoS string or attachment that rmw_zenoh would not accept."""


@dataclass(frozen=True)
class QoS:
    """The QoS profile a liveliness token advertises (rmw enum numbers)."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 42
    deadline: tuple[int, int] = (INFINITE_S, INFINITE_NS)
    lifespan: tuple[int, int] = (INFINITE_S, INFINITE_NS)
    liveliness: int = AUTOMATIC
    lease: tuple[int, int] = (INFINITE_S, INFINITE_NS)

    def to_keyexpr(self) -> str:
        """The canonical compact form: each value left empty when it is rmw_zenoh's default."""
        d = QoS()

        def v(name: str, i: int | None = None) -> str:
            mine, default = getattr(self, name), getattr(d, name)
            if i is not None:
                mine, default = mine[i], default[i]
            return "" if mine == default else str(mine)

        return ":".join(
            [
                v("reliability"),
                v("durability"),
                f"{v('history')},{v('depth')}",
                f"{v('deadline', 0)},{v('deadline', 1)}",
                f"{v('lifespan', 0)},{v('lifespan', 1)}",
                f"{v('liveliness')},{v('lease', 0)},{v('lease', 1)}",
            ]
        )


DEFAULT_QOS = QoS(depth=10)  # rclcpp's default profile: reliable, volatile, keep last 10
LATCHED_QOS = QoS(durability=TRANSIENT_LOCAL, depth=1)  # /map: a late subscriber gets the last
SENSOR_QOS = QoS(reliability=BEST_EFFORT, depth=5)  # rclcpp's sensor-data profile


def parse_qos(text: str) -> QoS:
    """The QoS of a token's chunk 12; empty values take rmw_zenoh's defaults."""
    groups = text.split(":")
    parts = [g.split(",") for g in groups]
    if len(groups) != 6 or [len(p) for p in parts] != [1, 1, 2, 2, 2, 3]:
        raise GraphError(f"bad QoS string {text!r}: expected 6 ':' groups of 1,1,2,2,2,3 values")
    d = QoS()
    try:
        values = [[int(x) if x else None for x in p] for p in parts]
    except ValueError:
        raise GraphError(f"bad QoS string {text!r}: values must be decimal numbers") from None
    if any(x is not None and x < 0 for p in values for x in p):
        raise GraphError(f"bad QoS string {text!r}: negative value")

    def pick(value, default):
        return default if value is None else value

    def pair(p, default):
        return (pick(p[0], default[0]), pick(p[1], default[1]))

    return QoS(
        reliability=pick(values[0][0], d.reliability),
        durability=pick(values[1][0], d.durability),
        history=pick(values[2][0], d.history),
        depth=pick(values[2][1], d.depth),
        deadline=pair(values[3], d.deadline),
        lifespan=pair(values[4], d.lifespan),
        liveliness=pick(values[5][0], d.liveliness),
        lease=pair(values[5][1:], d.lease),
    )


def mangle(name: str) -> str:
    """A ROS name as one key chunk: every '/' becomes '%'."""
    return name.replace("/", "%")


def data_key(domain: int, topic: str, msgtype: str) -> str:
    """The key a publisher puts on and a subscription declares (no wildcard)."""
    return f"{domain}/{_topic_chunks(topic)}/{dds_type_name(msgtype)}/{type_hash(msgtype)}"


def topic_pattern(domain: int, topic: str) -> str:
    """Every data key of ``topic``, whatever its type and hash (for spotting mismatches)."""
    return f"{domain}/{_topic_chunks(topic)}/*/*"


def _topic_chunks(topic: str) -> str:
    if not topic.startswith("/") or "//" in topic or topic == "/":
        raise GraphError(f"bad topic {topic!r}: give the fully qualified name, e.g. /scan")
    name = topic[1:]
    return name[:-1] if name.endswith("/") else name


def node_token(
    domain: int, zid: str, node_id: int, name: str, namespace: str = "/", enclave: str = "/"
) -> str:
    """The ``NN`` token of a node (chunks 0-8)."""
    return "/".join(
        [ADMIN, str(domain), zid, str(node_id), str(node_id), NODE, mangle(enclave)]
        + [mangle(namespace), mangle(name)]
    )


def endpoint_token(
    domain: int,
    zid: str,
    node_id: int,
    entity_id: int,
    kind: str,
    node_name: str,
    topic: str,
    msgtype: str,
    qos: QoS,
    namespace: str = "/",
    enclave: str = "/",
) -> str:
    """The ``MP``/``MS`` token of one publisher or subscription (13 chunks)."""
    if kind not in ENDPOINT_KINDS:
        raise GraphError(f"unknown endpoint kind {kind!r}")
    chunks = [ADMIN, str(domain), zid, str(node_id), str(entity_id), kind, mangle(enclave)]
    chunks += [mangle(namespace), mangle(node_name), mangle(topic), dds_type_name(msgtype)]
    chunks += [type_hash(msgtype), qos.to_keyexpr()]
    return "/".join(chunks)


@dataclass(frozen=True)
class Token:
    """A parsed liveliness token; the endpoint fields are '' for a node."""

    domain: int
    zid: str
    node_id: int
    entity_id: int
    kind: str
    enclave: str
    namespace: str
    node_name: str
    topic: str = ""
    type_name: str = ""
    type_hash: str = ""
    qos: QoS | None = None


def parse_token(key: str) -> Token:
    """A token as rmw_zenoh's ``Entity::make`` reads it (names unmangled)."""
    chunks = str(key).split("/")
    if len(chunks) < 9 or chunks[0] != ADMIN or any(not c for c in chunks):
        raise GraphError(f"not an rmw_zenoh liveliness token: {key!r}")
    kind = chunks[5]
    if kind != NODE and (kind not in ENDPOINT_KINDS or len(chunks) < 13):
        raise GraphError(f"token {key!r}: kind {kind!r} needs 13 chunks, has {len(chunks)}")
    try:
        domain, node_id, entity_id = int(chunks[1]), int(chunks[3]), int(chunks[4])
    except ValueError:
        raise GraphError(f"token {key!r}: domain and ids must be decimal") from None
    names = [c.replace("%", "/") for c in chunks[6:9]]
    if kind == NODE:
        return Token(domain, chunks[2], node_id, entity_id, kind, *names)
    topic = chunks[9].replace("%", "/")
    qos = parse_qos(chunks[12])
    return Token(domain, chunks[2], node_id, entity_id, kind, *names, topic, *chunks[10:12], qos)


def gid(token: str) -> bytes:
    """The 16-byte GID rmw_zenoh derives from a token: xxh3-128, low64 then high64, LE."""
    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(GID_SIZE, "little")


@dataclass(frozen=True)
class Attachment:
    """What every ROS sample carries beside its payload."""

    sequence: int
    timestamp_ns: int
    gid: bytes


def encode_attachment(sequence: int, timestamp_ns: int, publisher_gid: bytes) -> bytes:
    """The 33-byte form (zenoh-ext serialization of (int64, int64, [u8; 16]))."""
    if len(publisher_gid) != GID_SIZE:
        raise GraphError(f"a GID has {GID_SIZE} bytes, got {len(publisher_gid)}")
    return struct.pack("<qqB", sequence, timestamp_ns, GID_SIZE) + bytes(publisher_gid)


def decode_attachment(data: bytes) -> Attachment:
    """The 33-byte form, or the keyed 77-byte form of Jazzy 0.2.0-0.2.3."""
    data = bytes(data)
    if len(data) == ATTACHMENT_SIZE and data[16] == GID_SIZE:
        seq, ts = struct.unpack_from("<qq", data)
        return Attachment(seq, ts, data[17:])
    if data[:1] == bytes([len(_KEYED_FIELDS[0])]):
        return _decode_keyed(data)
    raise GraphError(f"bad attachment: {len(data)} bytes (expected {ATTACHMENT_SIZE})")


def _decode_keyed(data: bytes) -> Attachment:
    at, values = 0, []
    for name in _KEYED_FIELDS:
        n = data[at] if at < len(data) else -1
        if data[at + 1 : at + 1 + n] != name:
            raise GraphError(f"bad keyed attachment: expected field {name.decode()}")
        at += 1 + n
        if name == b"source_gid":
            if data[at : at + 1] != bytes([GID_SIZE]) or len(data) != at + 1 + GID_SIZE:
                raise GraphError("bad keyed attachment: the GID is not 16 bytes")
            values.append(data[at + 1 :])
        else:
            if len(data) < at + 8:
                raise GraphError("bad keyed attachment: truncated")
            values.append(struct.unpack_from("<q", data, at)[0])
            at += 8
    return Attachment(*values)
