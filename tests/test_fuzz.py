"""10,000 malformed payloads at every queryable and subscribed key of a live
learner and SLAM service: nothing crashes, every refusal is counted (and shows
in the monitor), and the replay buffer stays untouched."""

import json
import subprocess
import time

import msgpack
import numpy as np
import pytest

from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import SCHEMA_VERSION, decode, encode
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session
from tests.monitoring import snapshot
from tests.test_faults import wait_for

pytestmark = pytest.mark.integration  # every test here starts processes


def watch_until(zopts, check, timeout=120):
    """The first 1 s monitor window for which ``check(doc)`` holds: a window
    under load may catch no status, or one sent before the last request."""
    return wait_for(lambda: (d := snapshot(zopts, 1.0)) and check(d) and d, timeout)


def garbage(rng: np.random.Generator, i: int) -> bytes:
    """A rotating mix of the ways a payload can be wrong."""
    kind = i % 8
    if kind == 0:  # random bytes
        return rng.bytes(int(rng.integers(0, 2000)))
    if kind == 1:  # msgpack, not our envelope
        return msgpack.packb({"x": int(rng.integers(1000)), "y": [1, 2, 3]})
    if kind == 2:  # a schema version nobody speaks
        return msgpack.packb({"v": SCHEMA_VERSION + 7, "kind": "transitions", "body": {}})
    if kind == 3:  # an unknown kind
        return msgpack.packb({"v": SCHEMA_VERSION, "kind": "shutdown", "body": {}})
    obs = np.zeros((4, 87), np.float32)
    batch = dict(
        actor="fuzz",
        incarnation="f",
        seq=int(rng.integers(10**6)),
        policy_version=0,
        obs=obs,
        action=np.zeros((4, 2)),
        reward=np.zeros(4),
        next_obs=obs,
        terminated=np.zeros(4),
    )
    if kind == 4:  # wrong shapes
        return encode(
            "transitions",
            **{
                **batch,
                "obs": np.zeros((4, 5), np.float32),
                "next_obs": np.zeros((4, 5), np.float32),
            },
        )
    if kind == 5:  # NaN rewards, crafted past the encoder's own check
        body = {k: v for k, v in batch.items() if not isinstance(v, np.ndarray)}
        for k, v in batch.items():
            if isinstance(v, np.ndarray):
                a = np.full(v.shape, np.nan, "<f4") if k == "reward" else v.astype("<f4")
                body[k] = {"dtype": "<f4", "shape": list(a.shape), "data": a.tobytes()}
        return msgpack.packb(
            {"v": SCHEMA_VERSION, "kind": "transitions", "body": body}, use_bin_type=True
        )
    if kind == 6:  # an array header that lies about its size
        lie = {"dtype": "<f8", "shape": [10**9], "data": b"\x00" * 8}
        body = {
            "session": "s",
            "seq": 1,
            "odometry": lie,
            "ranges": {"dtype": "<f8", "shape": [80], "data": b""},
        }
        return msgpack.packb(
            {"v": SCHEMA_VERSION, "kind": "slam.update", "body": body}, use_bin_type=True
        )
    return rng.bytes(200_000) if i % 500 == 7 else b""  # big noise, now and then; or nothing


@pytest.mark.slow
def test_ten_thousand_bad_payloads_change_nothing(tmp_path):
    port = free_tcp_port()
    ns = f"fuzz{port}"
    ep = f"tcp/127.0.0.1:{port}"
    router = subprocess.Popen(
        cli_argv("router", "--listen", ep, "--namespace", ns),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    net = ["--connect", ep, "--namespace", ns]
    learner = subprocess.Popen(
        cli_argv(
            "learner",
            *net,
            "--out",
            str(tmp_path),
            "--ddpg.hidden=32",
            "--no-tensorboard",
            "--status-every=0.5",
            "--beams=80",
        ),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    slam = subprocess.Popen(
        cli_argv("slam", *net, "--service-id", "f0", "--rbpf.particles", "4", "--status-every=0.5"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    rng = np.random.default_rng(0)
    zopts = ZenohOptions(mode="client", connect=[ep], namespace=ns)
    try:
        with open_session(zopts) as session:
            deadline = time.monotonic() + 180
            while time.monotonic() < deadline:
                alive = [
                    str(r.ok.key_expr)
                    for r in session.liveliness().get(keys.alive_pattern(ns), timeout=2.0)
                    if r.ok is not None
                ]
                if any("/learner/" in a for a in alive) and any("/slam/" in a for a in alive):
                    break
                time.sleep(0.5)
            queryables = [
                keys.learner_ingest(ns),
                keys.slam_rpc(ns, "f0"),
                keys.learner_weights_query(ns),
            ]
            published = [
                keys.learner_status(ns),
                keys.actor_status(ns, "fuzz"),
                keys.actor_episode(ns, "fuzz"),
                keys.slam_status(ns, "f0"),
            ]
            errors = 0
            for i in range(10_000):
                payload = garbage(rng, i)
                if i % 4 == 3:  # telemetry keys (subscribed by the launcher and the monitor)
                    session.put(published[i % len(published)], payload)
                    continue
                for reply in session.get(queryables[i % 2], payload=payload, timeout=10.0):
                    errors += reply.ok is None
            # a junk weights query gets a reply that says why; a plain one gets weights
            reply = next(iter(session.get(queryables[2], payload=b"junk", timeout=10.0)))
            assert reply.ok is None and decode(reply.err.payload, expect="error")["reason"]
            reply = next(
                iter(session.get(queryables[2], payload=encode("weights.query"), timeout=10.0))
            )
            assert decode(reply.ok.payload, expect="weights")["obs_spec"]["beams"] == 80
            assert learner.poll() is None and slam.poll() is None and router.poll() is None
            assert errors == 7500  # every request on the two queryables got an error reply
        # i % 4 in (0, 2) went to the learner's ingest, i % 4 == 1 to the SLAM service;
        # wait for the statuses that count them all (a later one never counts fewer)
        doc = watch_until(
            zopts,
            lambda d: (
                (d["learner"] or {}).get("rejected", 0) >= 5000
                and d["slam"].get("f0", {}).get("rejected", 0) >= 2500
            ),
        )
        assert doc["learner"]["rejected"] == 5000 and doc["learner"]["replay_size"] == 0
        assert doc["slam"]["f0"]["rejected"] == 2500 and doc["slam"]["f0"]["sessions"] == 0
        assert doc["telemetry_undecodable"] == 0  # the monitor's own view since it joined
    finally:
        for p in (learner, slam, router):
            p.terminate()
        codes = [p.wait(timeout=60) for p in (learner, slam, router)]
    assert codes == [0, 0, 0]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["transitions_received"] == 0 and summary["rejected"] == 5000


@pytest.mark.slow
def test_bad_weights_and_bad_action_requests_change_nothing(tmp_path):
    """Garbage on the weights key an actor subscribes to and at the policy
    server's queryable: the actor keeps acting (rejects counted in its status,
    seen by the monitor), the server refuses each request and keeps serving."""
    port = free_tcp_port()
    ns = f"fuzzw{port}"
    ep = f"tcp/127.0.0.1:{port}"
    net = ["--connect", ep, "--namespace", ns]

    def start(*args):
        return subprocess.Popen(
            cli_argv(*args),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )

    procs = [
        start("router", "--listen", ep, "--namespace", ns),
        start(
            "learner",
            *net,
            "--out",
            str(tmp_path),
            "--ddpg.hidden=32",
            "--no-tensorboard",
            "--status-every=0.5",
        ),
        start(
            "actor",
            *net,
            "--id",
            "a0",
            "--slam",
            "truth",
            "--status-every",
            "0.5",
            "--batch-size",
            "16",
        ),
        start(
            "serve", *net, "--checkpoint", "results/policies/curiosity_env1.pt", "--http-port", "-1"
        ),
    ]
    rng = np.random.default_rng(1)
    zopts = ZenohOptions(mode="client", connect=[ep], namespace=ns)
    try:
        with open_session(zopts) as session:
            deadline = time.monotonic() + 180
            while time.monotonic() < deadline:
                doc = snapshot(zopts, 1.0)
                if doc["actors"].get("a0", {}).get("steps") and "serve" in doc["alive"]:
                    break
            for i in range(1000):
                session.put(keys.learner_weights(ns), garbage(rng, i))
            act = keys.serve_act(ns, "policy0")
            refused = 0
            for i in range(500):
                refused += sum(
                    r.ok is None for r in session.get(act, payload=garbage(rng, i), timeout=10.0)
                )
            good = next(
                iter(
                    session.get(
                        act, payload=encode("act", observation=np.ones((1, 87))), timeout=10.0
                    )
                )
            )
            assert refused == 500 and good.ok is not None
            # the ring keeps only the newest sample between steps: some garbage is read
            doc = watch_until(zopts, lambda d: d["actors"].get("a0", {}).get("weights_rejected"))
            a0 = doc["actors"]["a0"]
            assert a0["state"] == "ok" and a0["weights_rejected"] >= 1
            steps = a0["steps"]  # and the actor goes on stepping
            watch_until(zopts, lambda d: d["actors"].get("a0", {}).get("steps", 0) > steps, 60)
            assert all(p.poll() is None for p in procs)
    finally:
        for p in reversed(procs):
            p.terminate()
        codes = [p.wait(timeout=90) for p in reversed(procs)]
    assert codes == [0, 0, 0, 0]
