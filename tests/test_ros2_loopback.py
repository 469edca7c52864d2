"""The three ROS 2 nodes end to end through a Zenoh router, seen as ROS 2 sees them.

A Zenoh session in router mode on 127.0.0.1 stands in for rmw_zenohd;
``ros2 sim --world env2``, ``ros2 slam`` and ``ros2 explore --policy
frontier`` run as subprocesses joined to it, in ROS domain 3. The test side
plays ``ros2 topic echo``, written from the wire specification with zenoh,
rosbags and xxhash only (none of the nodes' code): it reads the liveliness
tokens, checks every attachment, decodes ``/map`` and requires the known area
to reach 90 % of env2's footprint (the world loader's ground truth) within
300 s at real-time factor 1. Then a late AdvancedSubscriber must get the
latched map, and bad input must be logged once while the nodes go on.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import xxhash
import zenoh
import zenoh.ext
from rosbags.typesys import Stores, get_typestore

pytestmark = pytest.mark.integration

DOMAIN = 3
DEADLINE_S = 300.0
GOAL = 0.9
TYPES = {
    "/map": ("nav_msgs::msg::dds_::OccupancyGrid_", "nav_msgs/msg/OccupancyGrid",
             "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7"),
    "/scan": ("sensor_msgs::msg::dds_::LaserScan_", "sensor_msgs/msg/LaserScan",
              "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828"),
    "/odom": ("nav_msgs::msg::dds_::Odometry_", "nav_msgs/msg/Odometry",
              "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"),
    "/cmd_vel": ("geometry_msgs::msg::dds_::Twist_", "geometry_msgs/msg/Twist",
                 "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"),
    "/tf": ("tf2_msgs::msg::dds_::TFMessage_", "tf2_msgs/msg/TFMessage",
            "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"),
    "/clock": ("rosgraph_msgs::msg::dds_::Clock_", "rosgraph_msgs/msg/Clock",
               "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564"),
}  # fmt: skip
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def key(topic: str) -> str:
    dds, _, rihs = TYPES[topic]
    return f"{DOMAIN}/{topic[1:]}/{dds}/{rihs}"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def zconfig(mode: str, **entries) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("timestamping/enabled", "true")
    for k, v in entries.items():
        conf.insert_json5(k.replace("__", "/"), json.dumps(v))
    return conf


def parse_qos(text: str) -> tuple[int, ...]:
    """rmw_zenoh's keyexpr_to_qos, from the spec: 6 groups, defaults for empty values."""
    groups = [g.split(",") for g in text.split(":")]
    assert [len(g) for g in groups] == [1, 1, 2, 2, 2, 3], text
    values = [int(v) if v else None for g in groups for v in g]
    assert all(v is None or v >= 0 for v in values), text
    reliability, durability = values[0] or 1, values[1] or 2
    return reliability, durability, values[3] or 42


class Echo:
    """The test's ``ros2 topic echo``: every sample of the watched topics, with
    its attachment, and the known area of the newest /map."""

    def __init__(self, session: zenoh.Session) -> None:
        self.samples: dict[str, list] = defaultdict(list)  # topic -> [(attachment, t_recv)]
        self.known_m2 = 0.0
        self.last_map: bytes | None = None
        self.clock = (0, 0)  # the newest /clock
        self.lock = threading.Lock()
        self.subs = [session.declare_subscriber(key(t), self._handler(t)) for t in TYPES]

    def _handler(self, topic: str):
        def on_sample(sample) -> None:
            att = sample.attachment
            with self.lock:
                self.samples[topic].append((att.to_bytes() if att else b"", time.time_ns()))
            if topic == "/clock":
                clock = TYPESTORE.deserialize_cdr(sample.payload.to_bytes(), TYPES[topic][1])
                self.clock = (clock.clock.sec, clock.clock.nanosec)
            if topic == "/map":
                payload = sample.payload.to_bytes()
                assert payload[:4] == b"\x00\x01\x00\x00"
                grid = TYPESTORE.deserialize_cdr(payload, TYPES[topic][1])
                known = int((np.asarray(grid.data) >= 0).sum())
                self.known_m2 = known * grid.info.resolution**2
                self.last_map = payload

        return on_sample


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    """The router, the test's client session, the three nodes and their logs."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router = zenoh.open(zconfig("router", listen__endpoints=[endpoint]))
    session = zenoh.open(zconfig("client", connect__endpoints=[endpoint]))
    tokens: set[str] = set()
    live = session.liveliness().declare_subscriber(
        f"@ros2_lv/{DOMAIN}/**", lambda s: tokens.add(str(s.key_expr)), history=True
    )
    echo = Echo(session)
    logs = tmp_path_factory.mktemp("ros2")
    env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN), "PYTHONUNBUFFERED": "1"}
    commands = {
        "sim": ["sim", "--world", "env2"],
        "slam": ["slam", "--particles", "20", "--map-size", "16"],
        "explore": ["explore", "--policy", "frontier"],
    }
    procs = {}
    for name, args in commands.items():
        out = open(logs / f"{name}.log", "w")  # noqa: SIM115 -- closed with the process
        procs[name] = subprocess.Popen(
            [sys.executable, "-m", "curiosity_mapper", "ros2", *args, "--connect", endpoint],
            stdout=out, stderr=subprocess.STDOUT, env=env,
        )  # fmt: skip
    started = time.monotonic()
    yield {
        "session": session, "echo": echo, "tokens": tokens, "procs": procs, "logs": logs,
        "started": started, "endpoint": endpoint,
    }  # fmt: skip
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs.values():
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
    live.undeclare()
    session.close()
    router.close()


def log_text(graph, name: str) -> str:
    return Path(graph["logs"], f"{name}.log").read_text()


def test_map_reaches_90_percent_of_the_footprint(graph):
    from curiosity_mapper.common.catalog import resolve_world  # ground truth, not node code

    world = resolve_world("env2")
    footprint_m2 = world.footprint_cells(0) * world.resolution**2
    echo = graph["echo"]
    while echo.known_m2 < GOAL * footprint_m2:
        elapsed = time.monotonic() - graph["started"]
        dead = {n: p.returncode for n, p in graph["procs"].items() if p.poll() is not None}
        assert not dead, f"nodes ended: {dead}\n" + "\n".join(
            log_text(graph, n)[-2000:] for n in dead
        )
        assert elapsed < DEADLINE_S, (
            f"after {elapsed:.0f} s the map knows {echo.known_m2:.1f} m2 of a "
            f"{footprint_m2:.1f} m2 footprint\n" + log_text(graph, "explore")[-2000:]
        )
        time.sleep(0.5)
    elapsed = time.monotonic() - graph["started"]
    print(
        f"\n[ros2 loopback] known {echo.known_m2:.1f} m2 >= {GOAL:.0%} of footprint "
        f"{footprint_m2:.1f} m2 after {elapsed:.0f} s wall-clock"
    )


def test_liveliness_tokens_announce_every_endpoint(graph):
    tokens = [t.split("/") for t in graph["tokens"]]
    nodes = {c[8]: (c[2], c[3]) for c in tokens if c[5] == "NN"}
    assert {"curiosity_sim", "curiosity_slam", "curiosity_explore"} <= set(nodes)
    for c in tokens:
        assert c[0] == "@ros2_lv" and c[1] == str(DOMAIN) and all(c)
        if c[5] == "NN":
            assert len(c) == 9 and c[3] == c[4]
            continue
        assert c[5] in ("MP", "MS") and len(c) == 13, c
        assert (c[2], c[3]) == nodes[c[8]]  # same zid and node id as the node's NN token
        topic = c[9].replace("%", "/")
        if topic in TYPES and c[10] == TYPES[topic][0]:
            assert c[11] == TYPES[topic][2]
        reliability, durability, _ = parse_qos(c[12])
        if topic == "/map":
            assert durability == 1
    endpoints = {(c[8], c[5], c[9]) for c in tokens if c[5] != "NN"}
    for expected in [
        ("curiosity_sim", "MP", "%scan"), ("curiosity_sim", "MP", "%odom"),
        ("curiosity_sim", "MP", "%tf"), ("curiosity_sim", "MP", "%clock"),
        ("curiosity_sim", "MS", "%cmd_vel"), ("curiosity_slam", "MS", "%scan"),
        ("curiosity_slam", "MS", "%odom"), ("curiosity_slam", "MP", "%map"),
        ("curiosity_slam", "MP", "%tf"), ("curiosity_explore", "MS", "%map"),
        ("curiosity_explore", "MS", "%tf"), ("curiosity_explore", "MP", "%cmd_vel"),
    ]:  # fmt: skip
        assert expected in endpoints


def test_attachments_carry_gid_and_sequence(graph):
    gids = defaultdict(set)  # topic -> GIDs of its MP tokens
    for t in graph["tokens"]:
        c = t.split("/")
        if c[5] == "MP":
            gids[c[9].replace("%", "/")].add(
                xxhash.xxh3_128_intdigest(t.encode()).to_bytes(16, "little")
            )
    echo = graph["echo"]
    with echo.lock:
        samples = {t: list(v) for t, v in echo.samples.items()}
    for topic in ("/map", "/scan", "/odom", "/cmd_vel", "/clock", "/tf"):
        assert samples.get(topic), f"no {topic} samples"
        by_gid = defaultdict(list)
        for att, received in samples[topic]:
            assert len(att) == 33 and att[16] == 0x10
            seq, ts = struct.unpack_from("<qq", att)
            assert abs(received - ts) < 5e9
            assert att[17:] in gids[topic]
            by_gid[att[17:]].append(seq)
        for seqs in by_gid.values():
            # Each publisher numbers its samples 1, 2, 3, ...: they arrive in
            # order and none twice. Like rmw_zenoh's, a reliable KEEP_LAST
            # publisher sends with congestion control DROP, so a loaded host
            # may lose a sample; the sequence then shows the gap (that is what
            # it is for), and the gaps stay rare.
            assert seqs == sorted(set(seqs)), (topic, seqs[:10])
            if topic != "/scan":  # reliable: the numbering starts at 1
                assert seqs[0] <= 2, (topic, seqs[:10])
                missing = seqs[-1] - len(seqs)
                assert missing <= max(2, 0.05 * seqs[-1]), (topic, missing, seqs[-1])


def test_late_subscriber_gets_the_latched_map(graph):
    session, echo = graph["session"], graph["echo"]
    assert echo.last_map is not None
    got = []
    late = zenoh.ext.declare_advanced_subscriber(
        session,
        key("/map"),
        lambda s: got.append((s.payload.to_bytes(), s.attachment)),
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=5),
        recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True),
        subscriber_detection=True,
    )
    deadline = time.monotonic() + 5
    while not got and time.monotonic() < deadline:
        time.sleep(0.05)
    late.undeclare()
    assert got, "a late AdvancedSubscriber got no map"
    payload, att = got[0]
    assert att is not None and len(att.to_bytes()) == 33
    grid = TYPESTORE.deserialize_cdr(payload, TYPES["/map"][1])
    assert grid.header.frame_id == "map" and grid.info.width > 0
    replies = list(
        session.get(f"{key('/map')}/@adv/**?_max=1", accept_replies=zenoh.ReplyKeyExpr.ANY)
    )
    assert any(r.ok is not None and r.ok.attachment is not None for r in replies)


def test_bad_input_is_logged_once_and_the_nodes_go_on(graph):
    session = graph["session"]
    gid = bytes(16)
    twist = TYPESTORE.types["geometry_msgs/msg/Twist"]
    vec = TYPESTORE.types["geometry_msgs/msg/Vector3"]
    good = bytes(TYPESTORE.serialize_cdr(twist(vec(0.0, 0.0, 0.0), vec(0.0, 0.0, 0.0)),
                                         "geometry_msgs/msg/Twist"))  # fmt: skip
    keyed = (
        b"\x0fsequence_number" + (1).to_bytes(8, "little")
        + b"\x10source_timestamp" + time.time_ns().to_bytes(8, "little")
        + b"\x0asource_gid\x10" + gid
    )  # fmt: skip
    session.put(key("/cmd_vel"), good, attachment=keyed)  # Jazzy 0.2.0-0.2.3's form: accepted
    for seq in (1, 2):
        att = struct.pack("<qqB", seq, time.time_ns(), 16) + gid
        session.put(key("/cmd_vel"), good[:11], attachment=att)  # malformed CDR
        wrong = key("/cmd_vel").rsplit("/", 1)[0] + "/RIHS01_" + "0" * 64
        session.put(wrong, good, attachment=att)  # a wrong type hash
        session.put(key("/cmd_vel"), good)  # no attachment
    scan_t = TYPESTORE.types["sensor_msgs/msg/LaserScan"]
    header = TYPESTORE.types["std_msgs/msg/Header"]
    stamp = TYPESTORE.types["builtin_interfaces/msg/Time"]
    ranges = np.array([np.nan, 0.0, -np.inf] * 120, np.float32)  # no usable beam at all
    now = header(stamp(*graph["echo"].clock), "base_link")  # pairs with the robot's odometry
    scan = scan_t(now, -np.pi, np.pi, 2 * np.pi / 360, 0.0, 0.1, 0.12, 3.5, ranges,
                  np.zeros(0, np.float32))  # fmt: skip
    payload = bytes(TYPESTORE.serialize_cdr(scan, "sensor_msgs/msg/LaserScan"))
    for seq in (1, 2):
        att = struct.pack("<qqB", seq, time.time_ns(), 16) + gid
        session.put(key("/scan"), payload, attachment=att)
    echo = graph["echo"]
    before = len(echo.samples["/clock"])
    time.sleep(3)
    assert len(echo.samples["/clock"]) > before + 5  # the simulator still runs
    for name, p in graph["procs"].items():
        assert p.poll() is None, f"{name} ended on bad input: {log_text(graph, name)[-2000:]}"
    sim = log_text(graph, "sim")
    assert sim.count("malformed CDR") == 1
    assert sim.count("does not match this node's type or hash") == 1
    assert sim.count("without attachment") == 1
    assert "bad attachment" not in sim and "bad keyed attachment" not in sim
    slam = log_text(graph, "slam")
    assert slam.count("beams with NaN, -inf or zero readings") == 1
    assert slam.count("no usable beam") == 1


def test_no_router_is_a_clear_error():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.run(
        [sys.executable, "-m", "curiosity_mapper", "ros2", "slam", "--connect", endpoint],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert f"no Zenoh router at {endpoint} (is rmw_zenohd running?)" in proc.stderr
    assert "Traceback" not in proc.stderr
