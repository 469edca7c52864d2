"""The monitor: its view of telemetry, and the CLI against a small real run."""

import json
import signal
import subprocess
import time

import numpy as np
import pytest

from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common.codec import encode
from curiosity_mapper.common.transport import free_tcp_port
from curiosity_mapper.monitor import RunView, describe
from tests.test_distributed import SMALL


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def status(role, ident, **stats):
    return encode("status", role=role, id=ident, stats=stats)


def test_view_flags_silent_and_gone_roles():
    clock = Clock()
    view = RunView("ns", silent_after=5.0, clock=clock)
    for role, ident in (
        ("actor", "a0"),
        ("actor", "a1"),
        ("learner", "learner"),
        ("slam", "slam0"),
    ):
        view.on_alive(f"ns/alive/{role}/{ident}/1-host-1", True)
    view.on_sample("ns/actor/a0/status", status("actor", "a0", steps=10, steps_per_s=5.0))
    view.on_sample("ns/actor/a1/status", status("actor", "a1", steps=3, steps_per_s=1.0))
    learner = status(
        "learner", "learner", replay_size=50, replay_capacity=1000, actors={"a0": {"gaps": 2}}
    )
    view.on_sample("ns/learner/status", learner)
    episode = {
        "actor": "a0",
        "episode": 1,
        "completeness": 0.5,
        "actions": 20,
        "length_m": 2.0,
        "return": 1.5,
        "crashed": False,
        "policy_version": 3,
        "world": "env1",
        "start": 0,
        "env_steps": 20,
    }
    view.on_sample("ns/actor/a0/episode", encode("episode", **episode))
    clock.t += 3.0
    view.on_sample("ns/actor/a1/status", status("actor", "a1", steps=9, steps_per_s=2.0))
    clock.t += 3.0
    view.on_alive("ns/alive/actor/a0/2-host-2", True)  # a0 restarted, its old token
    view.on_alive("ns/alive/actor/a0/1-host-1", False)  # leaves after the new one came
    view.on_alive("ns/alive/actor/a1/1-host-1", False)
    doc = view.snapshot()
    assert doc["actors"]["a0"]["state"] == "silent"  # alive, but 6 s without telemetry
    assert doc["actors"]["a1"]["state"] == "gone" and doc["actors"]["a1"]["steps"] == 9
    assert doc["actors"]["a0"]["last_episode"]["completeness"] == 0.5
    assert doc["learner"]["replay_fill"] == 0.05 and doc["learner"]["gaps"] == 2
    assert doc["slam"]["slam0"]["state"] == "silent"  # a token, never a status
    assert doc["alive"]["actor"] == ["a0"]


def test_view_counts_undecodable_telemetry():
    view = RunView("ns")
    view.on_sample("ns/actor/x/status", b"\x01\x02garbage")
    view.on_sample("ns/actor/x/status", encode("ok", detail="not telemetry"))
    assert view.snapshot()["telemetry_undecodable"] == 2 and not view.snapshot()["actors"]


def test_raw_lines_summarise_arrays_and_name_bad_payloads():
    line = describe(encode("act", observation=np.zeros((4, 87))))
    assert line.startswith("act ") and "<float64 (4, 87)>" in line
    assert "not a curiosity-mapper message" in describe(b"\xc1")


def cli(*args, timeout=60):
    return subprocess.run(
        cli_argv(*args),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.integration
@pytest.mark.slow
def test_monitor_sees_a_real_run(tmp_path):
    port = free_tcp_port()
    ns = f"mon{port}"
    net = ["--connect", f"tcp/127.0.0.1:{port}", "--namespace", ns]
    train = subprocess.Popen(
        cli_argv(
            "train",
            "--local",
            "--actors",
            "2",
            "--steps",
            "100000",
            "--out",
            str(tmp_path / "run"),
            "--port",
            str(port),
            "--namespace",
            ns,
            "--quiet",
            "--json",
            "--set=actor.noise.kind=param",
            "--set=actor.env.frontier_sectors=8",
            *SMALL,
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline, doc = time.monotonic() + 180, {}
        while time.monotonic() < deadline:
            proc = cli("monitor", *net, "--once", "--json", "--wait", "3")
            if proc.returncode == 1 and "could not reach" in proc.stderr:
                continue  # the run's router is not up yet: --once says so and ends
            assert proc.returncode == 0, proc.stderr[-2000:]
            doc = json.loads(proc.stdout.strip().splitlines()[-1])
            lr, sl = doc["learner"], doc["slam"].get("slam0", {})
            if (
                len(doc["actors"]) == 2
                and lr
                and (lr["updates"] or 0) > 0
                and (sl.get("updates_per_s") or 0) > 0
            ):
                break
        assert set(doc["actors"]) == {"actor0", "actor1"}, doc
        for a in doc["actors"].values():
            assert a["state"] == "ok" and a["steps"] > 0 and a["steps_per_s"] > 0
            assert a["policy_lag"] >= 0 and a["slam"]["service"] == "slam0"
            assert a["noise"]["kind"] == "param" and a["noise"]["param_sigma"] > 0
        lr = doc["learner"]
        assert lr["state"] == "ok" and lr["replay_size"] > 0 and 0 < lr["replay_fill"] < 1
        assert lr["updates"] > 0 and lr["rejected"] == 0 and lr["gaps"] == 0
        sl = doc["slam"]["slam0"]
        assert sl["state"] == "ok" and sl["sessions"] >= 1 and sl["updates_per_s"] > 0
        assert 0 < sl["latency_ms_p50"] <= sl["latency_ms_p99"]
        assert set(doc["alive"]) >= {"actor", "learner", "slam", "router"}

        out = tmp_path / "map.png"
        proc = cli("monitor", *net, "--map", "actor0", "--out", str(out), "--json")
        assert proc.returncode == 0, proc.stderr[-2000:]
        snap = json.loads(proc.stdout.strip().splitlines()[-1])
        assert out.stat().st_size > 10_000 and snap["trajectory_poses"] > 0
        assert snap["known_cells"] > 1000

        proc = cli("monitor", *net, "--raw", f"{ns}/learner/status", "--limit", "2")
        lines = proc.stdout.strip().splitlines()
        assert proc.returncode == 0 and len(lines) == 2 and " status " in lines[0]
        assert "replay_size" in lines[0]

        # piped, the tables keep their width (rich would cut them to 80 columns)
        proc = cli("monitor", *net, "--once", "--wait", "2")
        assert proc.returncode == 0 and "actor0" in proc.stdout, proc.stderr[-2000:]
        widest = max(len(line) for line in proc.stdout.splitlines())
        assert 80 < widest < 300, proc.stdout  # as wide as the tables, no padding
        assert "…" not in proc.stdout  # no column cut short

        other = ["--connect", f"tcp/127.0.0.1:{port}", "--namespace", f"{ns}x"]
        proc = cli("monitor", *other, "--once", "--json", "--wait", "1")
        assert proc.returncode == 0 and json.loads(proc.stdout.splitlines()[-1])["actors"] == {}
        assert f"nothing heard in namespace '{ns}x'" in proc.stderr

        proc = cli("monitor", *net, "--map", "nobody", "--wait", "1")
        assert proc.returncode != 0 and "no status from actor 'nobody'" in proc.stderr
    finally:
        train.send_signal(signal.SIGINT)
        out, err = train.communicate(timeout=120)
    assert train.returncode == 0, err[-2000:]
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["rejected"] == 0
    # the launcher gave the learner the actors' observation: 87 + 8 frontier sectors
    from curiosity_mapper.common.policy import load_policy

    _, meta = load_policy(summary["checkpoint"])
    assert meta["obs_dim"] == 95 and meta["frontier_sectors"] == 8
    assert meta["observation_layout"][-1] == {"name": "frontier_sectors", "start": 87, "size": 8}


def test_dashboard_renders_every_section():
    from rich.console import Console

    from curiosity_mapper.monitor import render

    clock = Clock()
    view = RunView("ns", clock=clock)
    view.on_alive("ns/alive/actor/a0/1-host-1", True)
    view.on_sample(
        "ns/actor/a0/status", status("actor", "a0", steps=10, steps_per_s=5.0, policy_lag=1)
    )
    view.on_sample("ns/slam/slam0/status", status("slam", "slam0", sessions=1, updates_per_s=9.5))
    console = Console(width=160, record=True)
    console.print(render(view.snapshot(), dropped=3))
    text = console.export_text()
    assert "a0" in text and "slam0" in text and "9.5" in text and "dropped: 3" in text


@pytest.mark.integration
def test_once_against_an_endpoint_that_is_not_up_says_so_within_its_wait():
    """It used to wait for the endpoint without end (a user's --once ran 200 s)."""
    port = free_tcp_port()  # nothing listens there
    argv = cli_argv(
        "monitor", "--connect", f"tcp/127.0.0.1:{port}", "--namespace", f"none{port}",
        "--once", "--json", "--wait", "1",
    )  # fmt: skip
    t0 = time.monotonic()
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert done.returncode == 1 and time.monotonic() - t0 < 30
    assert f"could not reach tcp/127.0.0.1:{port} in 5 s" in done.stderr, done.stderr
    assert ".rs:" not in done.stderr and "Traceback" not in done.stderr


def test_a_zenoh_error_reads_without_its_rust_source_location():
    from curiosity_mapper.common.transport import zenoh_reason

    exc = RuntimeError(
        "Unable to connect to any of [x]. Timeout! at /root/.cargo/a/b/orchestrator.rs:388."
    )
    assert zenoh_reason(exc) == "Unable to connect to any of [x]. Timeout!"
    assert zenoh_reason(RuntimeError("no location")) == "no location"
    nested = RuntimeError("listener: [in use (os error 98) at /root/.cargo/x/tcp.rs:61.]")
    assert zenoh_reason(nested) == "listener: [in use (os error 98)]"


@pytest.mark.integration
def test_an_actor_waiting_for_its_first_weights_shows_as_waiting_not_silent(tmp_path):
    """No learner yet: the actor is alive and says so; it used to send nothing
    until its first weights, and showed as silent with empty fields."""
    port = free_tcp_port()
    ep, ns = f"tcp/127.0.0.1:{port}", f"wait{port}"
    net = ["--connect", ep, "--namespace", ns]
    router = subprocess.Popen(cli_argv("router", "--listen", ep, "--namespace", ns))
    actor = subprocess.Popen(
        cli_argv("actor", *net, "--id", "a0", "--slam", "truth"),
        stderr=open(tmp_path / "a0.log", "wb"),  # noqa: SIM115
    )
    try:
        deadline, seen = time.monotonic() + 90, []
        while time.monotonic() < deadline:
            proc = cli("monitor", *net, "--once", "--json", "--wait", "3")
            if proc.returncode == 0:
                a0 = json.loads(proc.stdout.strip().splitlines()[-1])["actors"].get("a0")
                if a0 and a0["age_s"] is not None:
                    seen.append(a0["state"])
                    if len(seen) >= 3:  # a status every 2 s, each one waiting
                        break
        assert seen[-3:] == ["waiting"] * 3, (seen, (tmp_path / "a0.log").read_text()[-2000:])
        assert a0["steps"] == 0 and a0["alive"]
    finally:
        for p in (actor, router):
            p.send_signal(signal.SIGTERM)
        for p in (actor, router):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
    assert actor.returncode == 0, (tmp_path / "a0.log").read_text()[-2000:]
