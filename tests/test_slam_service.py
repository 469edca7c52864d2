import os
import signal
import subprocess
import time

import msgpack
import numpy as np
import pytest

from curiosity_mapper.bench.slam import record_route
from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common.catalog import resolve_world
from curiosity_mapper.common.codec import SCHEMA_VERSION, decode, encode
from curiosity_mapper.common.sim import SimConfig
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session
from curiosity_mapper.slam_service.client import (
    RemoteSlamPoseSource,
    SlamClient,
    SlamServiceError,
    pick_service,
)
from curiosity_mapper.slam_service.rbpf import RbpfConfig, map_spec_for
from curiosity_mapper.slam_service.sessions import SessionTable, SlamServiceConfig
from curiosity_mapper.wiring import make_env


@pytest.fixture(scope="module")
def world_route():
    world = resolve_world("env1")
    return world, record_route(world, SimConfig(), seed=0, max_steps=30)


def open_msg(world, route, session="s1"):
    spec = map_spec_for(world)
    return encode(
        "slam.open",
        session=session,
        initial_pose=route.truth[0],
        odometry=route.odom[0],
        ranges=route.ranges[0],
        shape=np.array(spec.shape),
        resolution=spec.resolution,
        origin=np.array(spec.origin),
        complete_cells=spec.complete_cells,
        seed=1,
    )


def update_msg(route, t, session="s1"):
    return encode(
        "slam.update", session=session, seq=t, odometry=route.odom[t], ranges=route.ranges[t]
    )


def test_session_table_serves_and_refuses_with_reasons(world_route):
    world, route = world_route
    table = SessionTable(SlamServiceConfig(rbpf=RbpfConfig(particles=8)))
    ok, reply = table.handle(open_msg(world, route))
    assert ok and decode(reply)["processed"]
    for t in range(1, 10):
        ok, reply = table.handle(update_msg(route, t))
        assert ok
    est = decode(reply)
    assert est.kind == "slam.result" and est["seq"] == 9 and 0 < est["completeness"] <= 1

    bad = {
        "unknown session": update_msg(route, 10, session="ghost"),
        "stale update": update_msg(route, 5),
        "80 beams": encode(
            "slam.update", session="s1", seq=11, odometry=np.zeros(3), ranges=np.ones(12)
        ),
        "schema version": b"\x83\xa1v\x07\xa4kind\xa5slam.\xa4body\x80",
        "not a msgpack": b"\xc1\xc1",
        "expected slam.open": encode("ok"),
    }
    for reason, payload in bad.items():
        ok, reply = table.handle(payload)
        assert not ok and reason in decode(reply, expect="error")["reason"], reason
    assert table.rejected == len(bad)
    ok, _ = table.handle(update_msg(route, 12))  # still serving
    assert ok
    ok, reply = table.handle(encode("slam.map", session="s1"))
    assert ok and decode(reply)["visits"].shape == map_spec_for(world).shape
    ok, _ = table.handle(encode("slam.close", session="s1"))
    assert ok and not table.sessions


def test_open_again_is_a_reset_and_idle_sessions_expire(world_route):
    world, route = world_route
    now = [0.0]
    table = SessionTable(
        SlamServiceConfig(idle_timeout=10, rbpf=RbpfConfig(particles=4)), clock=lambda: now[0]
    )
    table.handle(open_msg(world, route))
    table.handle(update_msg(route, 1))
    ok, reply = table.handle(open_msg(world, route))  # new episode, same session
    first = decode(reply)
    ok, _ = table.handle(update_msg(route, 1))  # sequence restarts
    assert ok and first["seq"] == -1
    now[0] = 100.0
    assert table.expire_idle() == ["s1"]
    ok, reply = table.handle(update_msg(route, 2))
    assert not ok and "open it again" in decode(reply)["reason"]


def test_full_service_refuses_new_sessions(world_route):
    world, route = world_route
    table = SessionTable(SlamServiceConfig(max_sessions=1, rbpf=RbpfConfig(particles=2)))
    assert table.handle(open_msg(world, route, "a"))[0]
    ok, reply = table.handle(open_msg(world, route, "b"))
    assert not ok and "full" in decode(reply)["reason"]


def test_rendezvous_pick_is_stable_and_balanced():
    services = [f"slam{i}" for i in range(3)]
    picks = [pick_service(f"actor{i}", services) for i in range(300)]
    counts = {s: picks.count(s) for s in services}
    assert min(counts.values()) > 60
    assert pick_service("actor7", services) == pick_service("actor7", list(reversed(services)))
    with pytest.raises(SlamServiceError):
        pick_service("a", [])


@pytest.fixture
def slam_process():
    port = free_tcp_port()
    ns = f"test{port}"
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = subprocess.Popen(
        cli_argv(
            "slam",
            "--listen",
            endpoint,
            "--namespace",
            ns,
            "--service-id",
            "t0",
            "--rbpf.particles",
            "16",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    yield proc, endpoint, ns
    if proc.poll() is None:
        proc.kill()
        proc.wait()


@pytest.mark.integration
def test_service_process_over_zenoh(world_route, slam_process):
    world, route = world_route
    proc, endpoint, ns = slam_process
    with open_session(ZenohOptions(connect=[endpoint], namespace=ns)) as session:
        source = RemoteSlamPoseSource(session, ns, "actor0", discover_timeout=60)
        assert source.client.service_id == "t0"  # found through its liveliness token
        est = source.reset(world, 0, route.truth[0], route.odom[0], route.ranges[0])
        assert est.processed
        for t in range(1, len(route.truth)):
            est = source.update(route.odom[t], route.ranges[t])
        assert np.hypot(*(est.pose[:2] - route.truth[-1][:2])) < 0.3
        grid = source.map()
        assert grid.known_cells > 1000

        # a malformed request gets an error reply that says why; the service goes on
        client = SlamClient(session, ns, "t0", timeout=10)
        with pytest.raises(SlamServiceError, match="unknown session"):
            client.request("slam.close", "ok", session="ghost")
        nan_odometry = np.array([0.0, np.nan, 0.0])
        crafted = msgpack.packb(
            {
                "v": SCHEMA_VERSION,
                "kind": "slam.update",
                "body": {
                    "session": source.session_name,
                    "seq": 999,
                    "odometry": {"dtype": "<f8", "shape": [3], "data": nan_odometry.tobytes()},
                    "ranges": {"dtype": "<f8", "shape": [80], "data": np.ones(80).tobytes()},
                },
            },
            use_bin_type=True,
        )
        for payload, reason in ((crafted, "contains NaN"), (b"\x00garbage", "msgpack")):
            replies = list(session.get(client.key, payload=payload, timeout=10))
            assert replies and replies[0].ok is None
            assert reason in decode(replies[0].err.payload)["reason"]
        stats = client.request("slam.stats", "slam.stats_reply")["stats"]
        assert stats["sessions"] == 1 and stats["rejected"] >= 2

        # a second session is served beside the first
        other = RemoteSlamPoseSource(session, ns, "actor1", service_id="t0")
        other.reset(world, 0, route.truth[0], route.odom[0], route.ranges[0])
        assert source.update(route.odom[-1], route.ranges[-1]).pose.shape == (3,)
        other.close()
        source.close()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 0
    out = proc.stdout.read()
    assert "slam service t0 up" in out and f"pid {proc.pid}" in out and "stopped" in out


@pytest.mark.integration
def test_client_reports_a_missing_service():
    port = free_tcp_port()
    with open_session(ZenohOptions(listen=[f"tcp/127.0.0.1:{port}"], namespace="nobody")) as s:
        t0 = time.monotonic()
        with pytest.raises(SlamServiceError, match="no SLAM service is alive"):
            RemoteSlamPoseSource(s, "nobody", "a0", discover_timeout=1.0)
        assert time.monotonic() - t0 < 15
        client = SlamClient(s, "nobody", "ghost", timeout=1.0)
        with pytest.raises(SlamServiceError, match="did not answer"):
            client.request("slam.stats", "slam.stats_reply")


def test_env_runs_with_the_in_process_rbpf():
    from curiosity_mapper.actors.policies import WanderPolicy

    env = make_env(pose_source="rbpf", max_actions=30)
    obs, info = env.reset(seed=0)
    policy = WanderPolicy(seed=0)
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(policy(obs))
        done = term or trunc
    assert np.hypot(*(info["pose_estimate"][:2] - info["pose"][:2])) < 0.3
    assert 0 < info["final_completeness"] <= 1
    assert abs(info["final_completeness"] - info["completeness"]) < 0.05
    env.close()


@pytest.mark.integration
def test_slam_command_help_and_bad_flags():
    out = subprocess.run(cli_argv("slam", "--help"), capture_output=True, text=True)
    assert out.returncode == 0 and "--service-id" in out.stdout and "--rbpf.particles" in out.stdout
    bad = subprocess.run(
        cli_argv("slam", "--namespace", "a/*"),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "bad namespace" in bad.stderr
    assert os.environ.get("NO_SUCH_VAR") is None


def _start_slam(endpoint, ns):
    return subprocess.Popen(
        cli_argv(
            "slam",
            "--listen",
            endpoint,
            "--namespace",
            ns,
            "--service-id",
            "t0",
            "--rbpf.particles",
            "16",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


@pytest.mark.integration
def test_env_survives_a_killed_and_restarted_slam_service(slam_process):
    from curiosity_mapper.actors.env import ApartmentExploreEnv
    from curiosity_mapper.actors.policies import WanderPolicy

    proc, endpoint, ns = slam_process
    with open_session(ZenohOptions(connect=[endpoint], namespace=ns)) as session:
        source = RemoteSlamPoseSource(session, ns, "actor0", timeout=5.0, discover_timeout=60)
        env = ApartmentExploreEnv(pose_source=source, max_actions=400)
        policy = WanderPolicy(80, 0)
        obs, _ = env.reset(seed=0)
        for _ in range(5):
            obs, _, terminated, truncated, info = env.step(policy(obs))
            assert not (terminated or truncated)
        proc.kill()  # kill -9: the service and every session it held are gone
        proc.wait()
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        assert truncated and not terminated  # cut short, not a terminal state
        assert "did not answer" in info["pose_source_lost"] and source.lost == 1
        assert 0 < info["final_completeness"] <= 1
        restarted = _start_slam(endpoint, ns)
        try:
            obs, info = env.reset()  # waits for the restarted service, opens a new session
            for _ in range(5):
                obs, _, terminated, truncated, info = env.step(policy(obs))
            assert not truncated and info["actions"] == 5
        finally:
            env.close()
            restarted.terminate()
            restarted.wait(timeout=30)
