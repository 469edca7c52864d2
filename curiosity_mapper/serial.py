"""``curiosity-mapper train --serial``: every role in this one process, no Zenoh.

The same learner, actor loop and ingest as ``train --local``, wired through
the in-process interfaces (:class:`QueueTransitionSink`,
:class:`NewestWeights`) instead of Zenoh, and stepped in turn, as Sample
Factory's serial runner does: each actor takes one env step, the learner
takes in whatever batches are queued and runs the updates the rate limiter
allows, publishing a new weights version every ``publish_every`` updates.
The SLAM service's filter runs in-process (an actor asking for the remote
service gets the same RBPF locally). Deterministic for a seed, so the fast
tests use it; same flags and JSON as ``--local``.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import sys
import threading
import time

from curiosity_mapper.actors.actor import ActorConfig, ActorLoop
from curiosity_mapper.actors.env import ApartmentExploreEnv
from curiosity_mapper.actors.sender import QueueTransitionSink
from curiosity_mapper.actors.weights import NewestWeights
from curiosity_mapper.common.config import from_dict, to_dict
from curiosity_mapper.common.files import atomic_write_text
from curiosity_mapper.common.policy import LocalPolicy
from curiosity_mapper.common.process import signals_set
from curiosity_mapper.common.runs import run_on_record, set_aside
from curiosity_mapper.launch import (
    CONFIG_FILE,
    actor_instance,
    check_run,
    prepared,
    sitting,
    summarize,
)
from curiosity_mapper.learner.learner import Learner
from curiosity_mapper.run_config import TrainConfig, as_dict, as_toml, provenance
from curiosity_mapper.wiring import in_process_pose_source


def _build_actors(train: TrainConfig, out: queue.Queue, weights: NewestWeights):
    loops, k = [], sitting(train)
    for i in range(train.run.actors):
        cfg = from_dict(ActorConfig, {**to_dict(train.actor), **actor_instance(train, i, k)})
        kind = "rbpf" if cfg.slam == "remote" else cfg.slam
        env = ApartmentExploreEnv(cfg.env, pose_source=in_process_pose_source(kind))
        spec = env.environment_spec
        sink = QueueTransitionSink(
            cfg.actor_id, spec.obs_dim, out, cfg.batch_size, spec=spec.to_dict()
        )
        loops.append(
            ActorLoop(
                cfg, env, LocalPolicy(), sink, weights, slam_info={"mode": f"{kind} (serial)"}
            )
        )
    return loops


class SerialRun:
    """The roles of one run, stepped in turn by :meth:`run`."""

    def __init__(self, cfg: TrainConfig) -> None:
        cfg = prepared(cfg)
        check_run(cfg)  # a bad world or flag fails before anything is built
        self.cfg, self.run = cfg, cfg.run
        run = cfg.run
        if not run.resume and run_on_record(run.out):
            moved = set_aside(run.out, time.strftime("%Y%m%dT%H%M%SZ", time.gmtime()))
            print(f"[train] {run.out} held an earlier run: moved to {moved}", file=sys.stderr)
        self.learner_cfg = cfg.learner
        self.queue: queue.Queue = queue.Queue()
        self.weights = NewestWeights()
        self.loops = _build_actors(cfg, self.queue, self.weights)
        self.spec = self.loops[0].env.environment_spec
        self.weights.spec = self.spec
        self.learner = Learner(self.learner_cfg, provenance=provenance(cfg, cfg.learner))
        atomic_write_text(run.out / CONFIG_FILE, as_toml(cfg))
        for loop in self.loops:
            self.learner.adopt(loop.env.environment_spec, f"actor {loop.cfg.actor_id}")
        self.stop = threading.Event()
        self.reports: dict[str, dict] = {}
        self._last_line = 0.0

    def publish(self) -> None:
        ddpg = self.learner.ddpg
        self.weights.publish(
            self.learner.version, ddpg.updates, ddpg.actor_weights(), self.spec.to_dict()
        )

    def _ingest(self) -> None:
        while True:
            try:
                payload = self.queue.get_nowait()
            except queue.Empty:
                return
            ok, reply = self.learner.ingest.handle(payload)
            if not ok:
                print(f"[train] the learner refused a batch: {reply!r}", file=sys.stderr)

    def _learn(self) -> None:
        """Every update the rate limiter allows now (it never waits here: the
        actors are this same thread)."""
        while not self.learner.done() and self.learner.try_update(wait=0.0):
            if self.learner.after_update():
                self.publish()
        self.learner.record_episodes()

    def _progress(self, t0: float) -> None:
        now = time.monotonic()
        if self.run.quiet or now - self._last_line < 10.0:
            return
        self._last_line = now
        steps = sum(loop.steps for loop in self.loops)
        print(
            f"[train] {now - t0:6.0f} s  episodes {len(self.learner.metrics.episodes):4d}"
            f"  env steps {steps:7d}  updates {self.learner.ddpg.updates:7d}"
            f"  policy v{self.learner.version}",
            file=sys.stderr,
            flush=True,
        )

    def run_all(self) -> str:
        self.publish()
        for loop in self.loops:
            loop.start()
        active, t0 = list(self.loops), time.monotonic()
        reason = "every actor finished its share"
        while active:
            if self.stop.is_set():
                reason = "stopped"
                break
            for loop in list(active):
                if not loop.step():
                    active.remove(loop)
                    self.reports[loop.cfg.actor_id] = loop.close()
            self._ingest()
            self._learn()
            self._progress(t0)
        for loop in active:  # stopped early: what they gathered still counts
            self.reports[loop.cfg.actor_id] = loop.close()
        self._ingest()
        return reason

    def summary(self, reason: str) -> dict:
        learner = self.learner.finish()
        self.learner.close()
        ids = [loop.cfg.actor_id for loop in self.loops]
        out = summarize(learner, self.reports, ids)
        pid = os.getpid()
        out["pids"] = {"learner": pid, "slam": pid, "actors": [pid] * len(ids)}
        out["exit_codes"] = {}
        out["mode"] = "serial"
        out["out"] = str(self.run.out)
        out["curves"] = str(self.run.out / "curves.png")
        out["stop_reason"] = reason
        return out


def train_serial(cfg: TrainConfig) -> dict:
    serial = SerialRun(cfg)
    with signals_set(serial.stop, (signal.SIGINT,)):
        reason = serial.run_all()
    result = serial.summary(reason)
    record = {
        "wall_time": time.time(),
        "mode": "serial",
        "config": as_dict(serial.cfg),
        "reports": serial.reports,
    }
    with open(serial.run.out / "launches.jsonl", "a") as fh:
        fh.write(json.dumps(record) + "\n")
    return result
