"""Acknowledged means durable: a learner killed with -9 at random moments (and
once by the fault hook in the middle of a checkpoint write) while two actors
send, resumed with --resume each time, ends holding every transition it
acknowledged, once, checked by (actor, step) id in its replay."""

import json
import os
import random
import signal
import subprocess
import threading
import time
from collections import Counter

import numpy as np
import pytest
import torch

from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import decode
from curiosity_mapper.common.runs import CHECKPOINTS, PATTERN
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session
from curiosity_mapper.learner.ingest import ORIGIN_BITS

pytestmark = pytest.mark.integration

ACTORS = ("a0", "a1")
KILLS = 5  # with SIGKILL at random moments, and one more by the fault hook
# The actors run until the test stops them, ~17,000-25,000 steps in all since the
# planners' candidates kernel made the training guide fast (20,000 overflowed once).
CAPACITY = 100_000
LEARNER = [
    "--ddpg.hidden=32",
    "--replay.min-size=50",
    f"--replay.capacity={CAPACITY}",  # nothing is evicted: the replay holds every step
    "--replay.samples-per-insert=0",  # no pacing: the actors send as fast as they run
    "--publish-every=5",
    "--checkpoint-every=150",
    "--no-tensorboard",
    "--status-every=0.3",
]


class Watch:
    """The newest status of the learner and of each actor, from Zenoh."""

    def __init__(self, session, ns: str) -> None:
        self.lock = threading.Lock()
        self.learner: dict | None = None
        self.actors: dict[str, dict] = {}
        self.subs = [session.declare_subscriber(keys.learner_status(ns), self._learner)]
        for a in ACTORS:
            self.subs.append(session.declare_subscriber(keys.actor_status(ns, a), self._actor))

    def _learner(self, sample) -> None:
        with self.lock:
            self.learner = decode(sample.payload.to_bytes(), expect="status")["stats"]

    def _actor(self, sample) -> None:
        msg = decode(sample.payload.to_bytes(), expect="status")
        with self.lock:
            self.actors[msg["id"]] = msg["stats"]

    def acked(self) -> dict[str, int]:
        with self.lock:
            return {a: s["acked_transitions"] for a, s in self.actors.items()}


def wait_for(check, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if value := check():
            return value
        time.sleep(0.1)
    raise AssertionError(f"not in time: {what}")


@pytest.mark.slow  # about 2 minutes: six learner starts on 2 cores
def test_every_acknowledged_transition_survives_six_learner_kills(tmp_path):
    rng = random.Random(44)
    port = free_tcp_port()
    ep, ns = f"tcp/127.0.0.1:{port}", f"kills{port}"
    net = ["--connect", ep, "--namespace", ns]
    out = tmp_path / "run"
    logs = tmp_path / "logs"
    logs.mkdir()
    procs = [subprocess.Popen(cli_argv("router", "--listen", ep, "--namespace", ns))]
    starts = []

    def learner(resume: bool, fault: str = "") -> subprocess.Popen:
        env = dict(os.environ, CURIOSITY_MAPPER_FAULT=fault) if fault else None
        err = open(logs / f"learner{len(starts)}.log", "wb")  # noqa: SIM115
        args = ["learner", *net, "--out", str(out), *LEARNER] + (["--resume"] if resume else [])
        proc = subprocess.Popen(cli_argv(*args), stderr=err, stdout=subprocess.DEVNULL, env=env)
        starts.append((proc, logs / f"learner{len(starts)}.log"))
        return proc

    def up(index: int) -> bool:
        return "learner up (pid" in starts[index][1].read_text()

    kills = []
    try:
        with open_session(ZenohOptions(mode="client", connect=[ep], namespace=ns)) as session:
            watch = Watch(session, ns)
            proc = learner(resume=False)
            actors = {
                a: subprocess.Popen(
                    cli_argv(
                        "actor",
                        *net,
                        "--id",
                        a,
                        "--slam",
                        "truth",
                        "--seed",
                        str(i),
                        "--batch-size",
                        "16",
                        "--set=ack_timeout=2",
                        "--status-every",
                        "0.3",
                        "--report",
                        str(tmp_path / f"{a}.json"),
                    ),
                    stdout=subprocess.DEVNULL,
                    stderr=open(logs / f"{a}.log", "wb"),  # noqa: SIM115
                )  # fmt: skip
                for i, a in enumerate(ACTORS)
            }
            procs += list(actors.values())
            plan = ["kill"] * KILLS
            plan.insert(2, "fault")  # the third restart dies in its first checkpoint
            for i, step in enumerate(plan):
                wait_for(lambda: up(len(starts) - 1), 90, "the learner up")
                for a, p in actors.items():
                    assert p.poll() is None, (logs / f"{a}.log").read_text()[-3000:]
                # Each kill lands while batches flow: once the actors were acked more.
                before = sum(kills[-1]["acked_before"].values()) if kills else 0
                if step == "kill":
                    wait_for(lambda b=before: sum(watch.acked().values()) > b, 90, "acks flowing")
                    time.sleep(rng.uniform(0.1, 2.0))
                    proc.send_signal(signal.SIGKILL)
                assert proc.wait(timeout=90) == -signal.SIGKILL
                time.sleep(0.8)  # the last acks and actor statuses arrive
                acked = watch.acked()
                with watch.lock:
                    watch.learner = None
                fault = i + 1 < len(plan) and plan[i + 1] == "fault"
                proc = learner(resume=True, fault="kill-in-checkpoint" if fault else "")
                kills.append({"how": step, "acked_before": acked})
            wait_for(lambda: up(len(starts) - 1), 90, "the last learner up")
            last = kills[-1]["acked_before"]
            wait_for(
                lambda: all(watch.acked().get(a, 0) > last.get(a, 0) + 200 for a in ACTORS),
                90,
                "acks flowing to both actors",
            )
            # The actors run until stopped (a step budget ran out before the
            # kills did on an idle host): SIGTERM, and they flush to the learner.
            for p in actors.values():
                p.send_signal(signal.SIGTERM)
            for a, p in actors.items():
                assert p.wait(timeout=30) == 0, (logs / f"{a}.log").read_text()[-3000:]
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=60) == 0
            for sub in watch.subs:
                sub.undeclare()
    finally:
        for p in procs + [p for p, _ in starts]:
            if p.poll() is None:
                p.kill()
                p.wait()

    # What each resume restored (its log line), against what the actors had been acked.
    for i, kill in enumerate(kills):
        text = starts[i + 1][1].read_text()
        line = next(x for x in text.splitlines() if "restored per actor:" in x)
        restored = json.loads(line.split("restored per actor:", 1)[1])
        kill["restored"] = restored
        kill["line"] = next(
            x
            for x in text.splitlines()
            if "acknowledged transitions:" in x or "nothing acknowledged" in x
        ).split("] ")[1]
        for a, n in kill["acked_before"].items():
            assert restored.get(a, 0) >= n, (i, kill)
        print(f"kill {i + 1} ({kill['how']}): acked {kill['acked_before']} -> {kill['line']}")
    reports = {a: json.loads((tmp_path / f"{a}.json").read_text()) for a in ACTORS}
    summary = json.loads((out / "summary.json").read_text())
    assert all(r["flushed"] and r["acked_transitions"] == r["env_steps"] for r in reports.values())
    assert summary["per_actor_transitions"] == {
        a: r["acked_transitions"] for a, r in reports.items()
    }
    assert summary["gaps"] == 0 and summary["lost_by_learner"] == 0
    # The replay: every acknowledged step of each actor once, by (actor, step) id.
    ckpt = torch.load(sorted((out / CHECKPOINTS).glob(PATTERN))[-1], weights_only=False)
    size = ckpt["replay"]["size"]
    total = sum(r["acked_transitions"] for r in reports.values())
    assert total < CAPACITY, f"{total} steps overflowed the replay: raise CAPACITY"
    origin = np.load(out / "replay" / "origin.npy", mmap_mode="r")[:size]
    seen = Counter(origin.tolist())
    assert max(seen.values()) == 1  # no step twice
    ordinal = {a: d["ordinal"] for a, d in ckpt["ingest"]["actors"].items()}
    want = {
        ordinal[a] << ORIGIN_BITS | k
        for a in ACTORS
        for k in range(reports[a]["acked_transitions"])
    }
    assert set(seen) == want


def test_an_actor_stops_on_sigterm_within_5_s_when_its_learner_is_gone(tmp_path):
    port = free_tcp_port()
    ep, ns = f"tcp/127.0.0.1:{port}", f"gone{port}"
    net = ["--connect", ep, "--namespace", ns]
    err = tmp_path / "learner.log"
    router = subprocess.Popen(cli_argv("router", "--listen", ep, "--namespace", ns))
    learner = subprocess.Popen(
        cli_argv("learner", *net, "--out", str(tmp_path / "run"), *LEARNER),
        stderr=open(err, "wb"),  # noqa: SIM115
    )
    report = tmp_path / "a0.json"
    actor = subprocess.Popen(
        cli_argv(
            "actor", *net, "--id", "a0", "--slam", "truth", "--batch-size", "16",
            "--report", str(report),
        ),
        stderr=open(tmp_path / "a0.log", "wb"),  # noqa: SIM115
    )  # fmt: skip
    try:
        with open_session(ZenohOptions(mode="client", connect=[ep], namespace=ns)) as session:
            watch = Watch(session, ns)
            wait_for(lambda: watch.acked().get("a0", 0) > 200, 120, "the actor acked")
        for p in (learner, router):  # gone, both, without a word
            p.send_signal(signal.SIGKILL)
            p.wait()
        time.sleep(1.0)  # the actor goes on a little: steps pile up unacknowledged
        t0 = time.monotonic()
        actor.send_signal(signal.SIGTERM)
        assert actor.wait(timeout=30) == 0
        took = time.monotonic() - t0
    finally:
        for p in (actor, learner, router):
            if p.poll() is None:
                p.kill()
                p.wait()
    assert took < 5.0, (took, (tmp_path / "a0.log").read_text()[-2000:])
    result = json.loads(report.read_text())
    assert not result["flushed"] and result["unacked_transitions"] > 0
    assert result["unacked_fate"] == "dropped"
