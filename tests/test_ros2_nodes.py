"""The three nodes' logic in one process, on a fake node (no Zenoh): what each
publishes for what it is given, and how it takes bad input."""

from __future__ import annotations

import logging
import time
from collections import Counter, defaultdict

import numpy as np
import pytest

from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.ros2 import messages


class FakePublisher:
    def __init__(self, sent: list) -> None:
        self.sent = sent

    def publish(self, msg) -> None:
        self.sent.append(msg)


class FakeNode:
    """What the nodes use of :class:`curiosity_mapper.ros2.node.Node`."""

    def __init__(self) -> None:
        self.sent: dict[str, list] = defaultdict(list)
        self.callbacks: dict[str, list] = defaultdict(list)
        self.problems: Counter = Counter()
        self.log = logging.getLogger("test.ros2")
        self.t_ns = 0

    def publisher(self, topic, msgtype, qos=None):
        return FakePublisher(self.sent[topic])

    def subscribe(self, topic, msgtype, callback, qos=None):
        self.callbacks[topic].append(callback)

    def problem(self, what: str) -> None:
        self.problems[what] += 1

    def now_ns(self) -> int:
        return self.t_ns

    def deliver(self, topic: str, msg) -> None:
        """As the real node does: through CDR bytes, then to every callback."""
        msg = messages.deserialize(messages.serialize(msg), msg.__msgtype__)
        for cb in self.callbacks[topic]:
            cb(msg)


@pytest.fixture
def sim():
    from curiosity_mapper.ros2.sim import SimNode, SimNodeConfig

    node = FakeNode()
    return SimNode(SimNodeConfig(world="env2"), node), node


def test_sim_publishes_clock_tf_odom_and_scan_and_obeys_cmd_vel(sim):
    robot, node = sim
    robot.step()
    assert [len(node.sent[t]) for t in ("/clock", "/tf", "/odom", "/scan")] == [1, 1, 1, 1]
    assert messages.nanoseconds(node.sent["/clock"][0].clock) == 100_000_000
    scan = node.sent["/scan"][0]
    assert len(scan.ranges) == 80 and scan.header.frame_id == "base_link"
    start = robot.sim.pose.copy()
    node.deliver("/cmd_vel", messages.twist(0.3, 0.0))
    for _ in range(5):
        robot.step()
    moved = robot.sim.pose[:2] - start[:2]
    assert 0.1 < np.hypot(*moved) < 0.2  # 0.3 m/s for 0.5 s, give or take the noise
    odom = node.sent["/odom"][-1]
    assert odom.header.frame_id == "odom" and odom.child_frame_id == "base_link"
    assert 0.1 < odom.pose.pose.position.x < 0.2  # the odom frame starts at the robot
    for _ in range(15):  # no new command for more than cmd_timeout: the robot stops
        robot.step()
    still = robot.sim.pose.copy()
    robot.step()
    assert np.allclose(still, robot.sim.pose)


def test_sim_ignores_a_non_finite_command(sim):
    robot, node = sim
    node.deliver("/cmd_vel", messages.twist(float("nan"), 0.0))
    robot.step()
    assert node.problems and robot.sim.pose[0] == pytest.approx(2.1, abs=0.05)


def test_slam_maps_the_sims_scans_and_publishes_map_to_odom(sim):
    from curiosity_mapper.ros2.slam import SlamNode, SlamNodeConfig

    robot, sim_node = sim
    node = FakeNode()
    slam = SlamNode(SlamNodeConfig(particles=4, map_size=16, map_period=0.5), node)
    sim_node.deliver("/cmd_vel", messages.twist(0.2, 0.3))
    for _ in range(20):
        robot.step()
        node.deliver("/odom", sim_node.sent["/odom"][-1])
        node.deliver("/scan", sim_node.sent["/scan"][-1])
        slam.handle(slam.scans.get_nowait())
    assert len(node.sent["/tf"]) == 20
    tf = node.sent["/tf"][-1].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("map", "odom")
    maps = node.sent["/map"]
    assert 2 <= len(maps) <= 5  # every 0.5 s of scan time, when a scan was processed
    grid = messages.grid_of(maps[-1])
    assert grid.known_cells * grid.resolution**2 > 10.0  # the first room, about 16 m2
    # a scan with a few bad beams is mapped (and the kind counted); one with none usable is not
    bad = sim_node.sent["/scan"][-1]
    bad.ranges[:10] = np.nan
    node.deliver("/scan", bad)
    slam.handle(slam.scans.get_nowait())
    bad.ranges[:] = 0.0
    node.deliver("/scan", bad)
    slam.handle(slam.scans.get_nowait())
    assert len(node.sent["/tf"]) == 21
    assert sorted(node.problems.values()) == [1, 2]


def ros_inputs(node: FakeNode, sim_node: FakeNode, map_msg) -> None:
    node.deliver("/scan", sim_node.sent["/scan"][-1])
    node.deliver("/odom", sim_node.sent["/odom"][-1])
    node.deliver("/map", map_msg)
    node.deliver("/tf", messages.transforms(0, [("map", "odom", np.zeros(3))]))


@pytest.mark.parametrize(
    "policy",
    ["frontier", "results/policies/curiosity_general.pt", "results/policies/explorer.pt"],
)
def test_explore_drives_from_ros_inputs(sim, policy):
    from curiosity_mapper.common.occupancy import OccupancyGrid
    from curiosity_mapper.ros2.explore import ExploreNode, ExploreNodeConfig

    robot, sim_node = sim
    robot.step()
    grid = OccupancyGrid((160, 160), 0.05, (-4.0, -4.0))
    grid.integrate(np.zeros(3), robot.sim.ranges, robot.sim.offsets, 10.0, 10.0)
    node = FakeNode()
    explore = ExploreNode(ExploreNodeConfig(policy=policy, stamped=True), node)
    explore.decide()
    assert not node.sent["/cmd_vel"]  # nothing to act on yet
    ros_inputs(node, sim_node, messages.occupancy_msg(0, "map", grid))
    explore.decide()
    cmd = node.sent["/cmd_vel"][-1]
    assert cmd.__msgtype__ == messages.TWIST_STAMPED
    v, w = messages.velocity(cmd)
    assert 0 <= v <= 0.4 and abs(w) <= 1.0 and (v or w)


def test_explore_stops_the_robot_when_done_and_on_silence(sim):
    from curiosity_mapper.common.occupancy import OccupancyGrid
    from curiosity_mapper.ros2.explore import ExploreNode, ExploreNodeConfig

    robot, sim_node = sim
    robot.step()
    node = FakeNode()
    explore = ExploreNode(ExploreNodeConfig(policy="frontier", timeout=0.2), node)
    explore.moving = True
    grid = OccupancyGrid((40, 40), 0.05, (-1.0, -1.0))
    grid.visits[:] = 1  # all known, all free: no frontier left
    ros_inputs(node, sim_node, messages.occupancy_msg(0, "map", grid))
    explore.decide()
    assert explore.policy.finished and messages.velocity(node.sent["/cmd_vel"][-1]) == (0, 0)
    explore.policy.finished, explore.moving = False, True
    time.sleep(0.3)  # no scan or odometry for longer than the timeout
    explore.decide()
    explore.decide()
    assert len(node.sent["/cmd_vel"]) == 2 and not explore.moving


def test_explore_refuses_an_unknown_policy():
    from curiosity_mapper.ros2.explore import ExploreNode, ExploreNodeConfig

    with pytest.raises(ConfigError, match="no such policy file"):
        ExploreNode(ExploreNodeConfig(policy="no/such.pt"), FakeNode())


def test_explore_names_the_policies_evaluate_takes():
    from curiosity_mapper.evaluate import BUILTIN_POLICIES
    from curiosity_mapper.ros2.explore import POLICY_NAMES

    assert tuple(POLICY_NAMES) == tuple(BUILTIN_POLICIES)
