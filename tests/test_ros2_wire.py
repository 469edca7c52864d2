# ruff: noqa: E501 -- golden literals are kept whole, as the spec prints them
"""rmw_zenoh's wire format against golden bytes and strings.

Every expected value below is copied from the wire specification (ROS2.md
sections 5 and 9(a): RIHS01 hashes, CDR payloads, tokens, GIDs, the
attachment), which were checked there against rmw_zenoh's own code and
Fast-CDR; none is produced by the code under test.
"""

from __future__ import annotations

import numpy as np
import pytest

from curiosity_mapper.common.ros2 import graph, messages
from curiosity_mapper.common.ros2.session import RouterUnreachable, domain_id, open_client

HASHES = {
    "sensor_msgs/msg/LaserScan": "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828",
    "nav_msgs/msg/Odometry": "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "geometry_msgs/msg/Twist": "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    "geometry_msgs/msg/TwistStamped": "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
    "nav_msgs/msg/OccupancyGrid": "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7",
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "rosgraph_msgs/msg/Clock": "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
    "std_msgs/msg/String": "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
}
ZID = "8a2c3e0d1f4b5a6978e1d2c3b4a59687"
NODE_TOKEN = "@ros2_lv/0/8a2c3e0d1f4b5a6978e1d2c3b4a59687/0/0/NN/%/%/zenoh_py_bridge"
SCAN_TOKEN = (
    "@ros2_lv/0/8a2c3e0d1f4b5a6978e1d2c3b4a59687/0/1/MP/%/%/zenoh_py_bridge/%scan/"
    "sensor_msgs::msg::dds_::LaserScan_/"
    "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828/::,10:,:,:,,"
)
MAP_TOKEN = (
    "@ros2_lv/0/8a2c3e0d1f4b5a6978e1d2c3b4a59687/0/2/MP/%/%/zenoh_py_bridge/%map/"
    "nav_msgs::msg::dds_::OccupancyGrid_/"
    "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7/:1:,1:,:,:,,"
)
CMD_TOKEN = (
    "@ros2_lv/0/8a2c3e0d1f4b5a6978e1d2c3b4a59687/0/3/MS/%/%/zenoh_py_bridge/%cmd_vel/"
    "geometry_msgs::msg::dds_::Twist_/"
    "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a/::,10:,:,:,,"
)
GIDS = {
    NODE_TOKEN: "942042d9120460b394d48eb534f544c8",
    SCAN_TOKEN: "abd810c72477eef4995efed71d691354",
    MAP_TOKEN: "0e9d307d51b6fdbabd81b74fc683f323",
    CMD_TOKEN: "31809f17e7f4d716c67a12a8a87868c5",
}
ATTACHMENT = "010000000000000000002a36fe9c9717100e9d307d51b6fdbabd81b74fc683f323"
TWIST_CDR = "00010000000000000000e03f" + "0000000000000000" * 4 + "333333333333d3bf"


@pytest.mark.parametrize("msgtype", sorted(HASHES))
def test_type_hashes(msgtype):
    assert messages.type_hash(msgtype) == HASHES[msgtype]


def test_data_keys():
    assert graph.data_key(0, "/scan", "sensor_msgs/msg/LaserScan") == (
        "0/scan/sensor_msgs::msg::dds_::LaserScan_/" + HASHES["sensor_msgs/msg/LaserScan"]
    )
    assert graph.data_key(0, "/robot1/cmd_vel", "geometry_msgs/msg/Twist") == (
        "0/robot1/cmd_vel/geometry_msgs::msg::dds_::Twist_/" + HASHES["geometry_msgs/msg/Twist"]
    )
    assert graph.data_key(7, "/map", "nav_msgs/msg/OccupancyGrid") == (
        "7/map/nav_msgs::msg::dds_::OccupancyGrid_/" + HASHES["nav_msgs/msg/OccupancyGrid"]
    )
    assert graph.data_key(0, "/tf_static", "tf2_msgs/msg/TFMessage") == (
        "0/tf_static/tf2_msgs::msg::dds_::TFMessage_/" + HASHES["tf2_msgs/msg/TFMessage"]
    )
    with pytest.raises(graph.GraphError):
        graph.data_key(0, "scan", "sensor_msgs/msg/LaserScan")


def test_qos_strings():
    assert graph.DEFAULT_QOS.to_keyexpr() == "::,10:,:,:,,"
    assert graph.LATCHED_QOS.to_keyexpr() == ":1:,1:,:,:,,"
    assert graph.SENSOR_QOS.to_keyexpr() == "2::,5:,:,:,,"
    explicit = "1:2:1,10:9223372036,854775807:9223372036,854775807:1,9223372036,854775807"
    assert graph.parse_qos(explicit) == graph.DEFAULT_QOS
    assert graph.parse_qos(":1:,1:,:,:,,").durability == 1
    for bad in ("::,10:,:,:,", "1:2", "x::,10:,:,:,,", "-1::,10:,:,:,,"):
        with pytest.raises(graph.GraphError):
            graph.parse_qos(bad)


def test_tokens_and_gids():
    scan_type = "sensor_msgs/msg/LaserScan"
    assert graph.node_token(0, ZID, 0, "zenoh_py_bridge") == NODE_TOKEN
    assert (
        graph.endpoint_token(
            0, ZID, 0, 1, "MP", "zenoh_py_bridge", "/scan", scan_type, graph.DEFAULT_QOS
        )
        == SCAN_TOKEN
    )
    assert (
        graph.endpoint_token(
            0, ZID, 0, 2, "MP", "zenoh_py_bridge", "/map", "nav_msgs/msg/OccupancyGrid",
            graph.LATCHED_QOS,
        )
        == MAP_TOKEN
    )  # fmt: skip
    assert (
        graph.endpoint_token(
            0, ZID, 0, 3, "MS", "zenoh_py_bridge", "/cmd_vel", "geometry_msgs/msg/Twist",
            graph.DEFAULT_QOS,
        )
        == CMD_TOKEN
    )  # fmt: skip
    for token, expected in GIDS.items():
        assert graph.gid(token).hex() == expected


def test_parse_tokens():
    node = graph.parse_token(NODE_TOKEN)
    assert (node.kind, node.zid, node.node_id, node.node_name, node.namespace) == (
        "NN", ZID, 0, "zenoh_py_bridge", "/"
    )  # fmt: skip
    m = graph.parse_token(MAP_TOKEN)
    assert (m.kind, m.topic, m.entity_id, m.qos.durability, m.qos.depth) == ("MP", "/map", 2, 1, 1)
    assert m.type_hash == HASHES["nav_msgs/msg/OccupancyGrid"]
    with pytest.raises(graph.GraphError):
        graph.parse_token(MAP_TOKEN.replace("/%map/", "//"))
    with pytest.raises(graph.GraphError):
        graph.parse_token("@ros2_lv/0/" + ZID + "/0/1/MP/%/%/n")


def test_attachment():
    gid = bytes.fromhex(GIDS[MAP_TOKEN])
    assert graph.encode_attachment(1, 1700000000000000000, gid).hex() == ATTACHMENT
    att = graph.decode_attachment(bytes.fromhex(ATTACHMENT))
    assert (att.sequence, att.timestamp_ns, att.gid) == (1, 1700000000000000000, gid)
    # the keyed form of Jazzy 0.2.0-0.2.3 (77 bytes) reads the same
    keyed = (
        b"\x0fsequence_number" + (5).to_bytes(8, "little")
        + b"\x10source_timestamp" + (7).to_bytes(8, "little")
        + b"\x0asource_gid\x10" + gid
    )  # fmt: skip
    assert len(keyed) == 77
    assert graph.decode_attachment(keyed) == graph.Attachment(5, 7, gid)
    for bad in (b"", b"\x00" * 32, keyed[:-1]):
        with pytest.raises(graph.GraphError):
            graph.decode_attachment(bad)


def test_cdr_golden_payloads():
    assert messages.serialize(messages.twist(0.5, -0.3)).hex() == TWIST_CDR
    assert messages.serialize(messages.clock(1700000000 * 10**9 + 5)).hex() == (
        "0001000000f1536505000000"
    )
    assert messages.serialize(messages.transforms(0, [])).hex() == "0001000000000000"
    stamped = messages.serialize(messages.twist_stamped(7 * 10**9 + 8, "base_link", 0.5, -0.3))
    assert len(stamped) == 76
    assert stamped.hex() == (
        "0001000007000000080000000a000000626173655f6c696e6b000000" + TWIST_CDR[8:]
    )


def test_cdr_round_trip_and_errors():
    msg = messages.deserialize(bytes.fromhex(TWIST_CDR), "geometry_msgs/msg/Twist")
    assert messages.velocity(msg) == (0.5, -0.3)
    with pytest.raises(messages.MessageError):
        messages.deserialize(bytes.fromhex(TWIST_CDR)[:20], "geometry_msgs/msg/Twist")
    with pytest.raises(messages.MessageError):
        messages.deserialize(b"junk", "geometry_msgs/msg/Twist")


def test_resample_scan_any_beam_count():
    # 360 beams from -pi, as many real scanners give, one with every kind of bad reading
    n = 360
    ranges = np.full(n, 2.0, np.float32)
    ranges[180] = 1.0  # straight ahead (angle 0)
    ranges[270] = np.inf  # +90 deg: no return
    ranges[0] = np.nan  # -180 deg
    ranges[90] = 0.0  # -90 deg
    scan = messages.laser_scan(0, "laser", ranges, 0.1, 3.5, 0.1)
    scan.angle_min, scan.angle_increment = -np.pi, 2 * np.pi / n
    out, invalid = messages.resample_scan(scan, 4, 10.0)
    assert out[0] == 1.0 and out[1] == 10.0
    assert np.isnan(out[2]) and np.isnan(out[3])
    assert invalid == 2


def test_occupancy_grid_round_trip():
    from curiosity_mapper.common.occupancy import OccupancyGrid

    grid = OccupancyGrid((3, 4), 0.05, (-1.0, 2.0))
    grid.visits[1, 2], grid.hits[1, 2] = 4, 4
    grid.visits[0, 0] = 3
    msg = messages.occupancy_msg(5, "map", grid)
    back = messages.grid_of(messages.deserialize(messages.serialize(msg), messages.OCCUPANCY_GRID))
    assert back.origin == (-1.0, 2.0) and back.hits.shape == (3, 4)
    assert list(msg.data[:5]) == [0, -1, -1, -1, -1] and msg.data[6] == 100
    assert back.occupied()[1, 2] and back.known().sum() == 2


def test_frames():
    a, b = np.array([1.0, 2.0, np.pi / 2]), np.array([0.5, 0.0, 0.1])
    ab = messages.chain(a, b)
    assert np.allclose(ab, [1.0, 2.5, np.pi / 2 + 0.1])
    assert np.allclose(messages.chain(messages.inverse(a), ab), b)


def test_domain_id():
    assert domain_id({}) == 0 and domain_id({"ROS_DOMAIN_ID": "7"}) == 7
    with pytest.raises(ValueError):
        domain_id({"ROS_DOMAIN_ID": "x"})


def test_no_router_names_the_endpoint():
    from curiosity_mapper.common.transport import free_tcp_port

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with pytest.raises(RouterUnreachable, match=f"no Zenoh router at {endpoint}"):
        open_client(endpoint, timeout_ms=500)
