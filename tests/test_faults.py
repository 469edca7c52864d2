"""Faults on loopback: an actor killed with -9 and restarted under the same id;
two runs on one router in different namespaces."""

import signal
import subprocess
import time

import pytest

from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port
from tests.monitoring import snapshot as monitor_snapshot

pytestmark = pytest.mark.integration  # every test here starts processes

LEARNER = [
    "--ddpg.hidden=32",
    "--replay.min-size=50",
    "--publish-every=5",
    "--no-tensorboard",
    "--status-every=0.5",
]


def cli(*args):
    return subprocess.Popen(
        cli_argv(*args),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def actor(net, ident, *extra):
    return cli(
        "actor",
        *net,
        "--id",
        ident,
        "--slam",
        "truth",
        "--batch-size",
        "16",
        "--status-every",
        "0.5",
        *extra,
    )


def snapshot(ep, ns):
    return monitor_snapshot(ZenohOptions(mode="client", connect=[ep], namespace=ns), 2.0)


def wait_for(check, timeout=180):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(0.5)
    raise AssertionError("condition not met in time")


def learner_value(doc: dict, name: str, missing=None):
    """A field of the learner in a monitor snapshot; ``missing`` when this
    window caught no learner status (or no learner at all)."""
    value = (doc["learner"] or {}).get(name)
    return missing if value is None else value


def first_value(read, timeout=180):
    """``read()``'s first value that is not None: a status field, from the first
    snapshot that holds one (a window under load may catch no status)."""
    return wait_for(lambda: [v] if (v := read()) is not None else None, timeout)[0]


@pytest.mark.slow
def test_killed_actor_rejoins_and_other_namespaces_stay_apart(tmp_path):
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    a, b = f"runA{port}", f"runB{port}"
    procs = [cli("router", "--listen", ep, "--namespace", a)]
    try:
        for ns in (a, b):
            procs.append(
                cli(
                    "learner",
                    "--connect",
                    ep,
                    "--namespace",
                    ns,
                    "--out",
                    str(tmp_path / ns),
                    *LEARNER,
                )
            )
        net_a = ["--connect", ep, "--namespace", a]
        first = actor(net_a, "a0")
        procs.append(first)

        def received(ns, ident):
            lr = snapshot(ep, ns)["learner"]
            return lr and lr["state"] == "ok" and lr["actors_seen"] == [ident] and lr

        wait_for(lambda: received(a, "a0") and received(a, "a0")["replay_size"] > 200)
        first.send_signal(signal.SIGKILL)  # no flush, no goodbye
        first.wait()
        before = first_value(lambda: learner_value(snapshot(ep, a), "replay_size"))
        # The learner goes on without it, and the actor's token went with the
        # process. Both are watched for with a deadline, not sampled once after
        # a sleep: on a loaded CI runner one 2 s listening window once saw no
        # learner status at all ('silent'), where the test passes alone.
        wait_for(
            lambda: (
                learner_value(d := snapshot(ep, a), "state") == "ok"
                and "a0" not in d["alive"].get("actor", [])
            ),
            timeout=60,
        )
        assert procs[1].poll() is None  # run A's learner never stopped
        procs.append(actor(net_a, "a0", "--seed", "5"))  # a new process, the same id
        doc = wait_for(
            lambda: (
                (d := snapshot(ep, a))["actors"].get("a0", {}).get("state") == "ok"
                and learner_value(d, "replay_size", 0) > before + 200
                and d
            )
        )
        assert doc["learner"]["gaps"] == 0 and doc["learner"]["rejected"] == 0
        # run B shares the router but never saw run A's actor or its data
        other = wait_for(
            lambda: learner_value(d := snapshot(ep, b), "replay_size") is not None and d
        )
        assert other["learner"]["replay_size"] == 0 and other["learner"]["actors_seen"] == []
        assert other["actors"] == {} and set(other["alive"]) == {"learner"}
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.mark.slow
def test_eight_light_actors_lose_nothing(tmp_path):
    from tests.test_distributed import train

    result = train(
        tmp_path,
        "--steps",
        "1600",
        "--actors",
        "8",
        "--set=actor.slam=truth",
        "--set=actor.batch_size=32",
        timeout=600,
    )
    per_actor = result["per_actor_transitions"]
    assert per_actor == {f"actor{i}": 200 for i in range(8)}
    assert result["gaps"] == 0 and result["rejected"] == 0
    assert all(code == 0 for code in result["exit_codes"].values())


@pytest.mark.slow
def test_learner_killed_while_checkpointing_resumes_every_time(tmp_path):
    """kill -9 at arbitrary moments of a learner that checkpoints every few
    updates (so some kills land mid-write): every restart with --resume comes
    up from the newest readable checkpoint and its policy versions go on."""
    import random

    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    ns = f"ck{port}"
    net = ["--connect", ep, "--namespace", ns]
    out = str(tmp_path / "run")
    args = ["learner", *net, "--out", out, *LEARNER, "--checkpoint-every=3", "--checkpoint-keep=2"]
    procs = [cli("router", "--listen", ep, "--namespace", ns), actor(net, "a0")]
    rng = random.Random(0)
    versions = []
    try:
        learner = cli(*args)
        for _ in range(4):
            lr = wait_for(
                lambda: (
                    (d := snapshot(ep, ns)["learner"])
                    and d["state"] == "ok"
                    and d["updates"] > 0
                    and d
                )
            )
            versions.append(lr["policy_version"])
            time.sleep(rng.uniform(0.5, 3.0))
            learner.send_signal(signal.SIGKILL)
            learner.wait()
            learner = cli(*args, "--resume")
        lr = wait_for(lambda: (d := snapshot(ep, ns)["learner"]) and d["state"] == "ok" and d)
        versions.append(lr["policy_version"])
        learner.terminate()
        assert learner.wait(timeout=60) == 0
    finally:
        for p in procs:
            p.terminate()
            p.wait(timeout=60)
    assert versions == sorted(versions) and versions[-1] > versions[0]
