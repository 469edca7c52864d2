"""The explorer learner's side of data collection: hand out training flats,
take each episode's samples in, and acknowledge them once they are durable.

The learned explorer is fitted on labelled replans (``curiosity_mapper/
explorer_train.py``); collecting them is the slow part, so it runs on this
project's actor-learner system over Zenoh. A collector (``explorer-actor``,
``actors/explorer_collector.py``, on this machine or another) asks
:func:`~curiosity_mapper.common.keys.explorer_jobs` for a flat, drives one
episode on it and sends the samples to :func:`~curiosity_mapper.common.keys.
explorer_shards`, in parts (a long episode's samples exceed one message).
:class:`ShardStore` keeps the books:

- a job is leased to the collector that asked. A collector's lease ends when
  its liveliness token goes (the process died, or the network cut it off:
  its flat goes to the next that asks), when ``lease_s`` seconds ran out (a
  collector that hangs with its token alive), or when it asks again (it
  only asks once it has delivered);
- the parts of a shard are held in memory until all are in; then the shard
  is written to ``flat_SEED.npz`` (a temporary file, synced, renamed, and the
  folder synced) before the last part's ack says ``stored``: only that ack
  means the samples survive a crash of the learner, and a shard is on disk
  whole or not at all. A collector keeps its shard until then, and sends
  the parts an ack lists as missing again (a learner restarted between
  parts holds none);
- a shard for a flat already on disk (a lease that ran out, then both
  delivered; an ack lost on the way back) is acknowledged as a stored
  duplicate and not written again: the episode is deterministic, so the
  copies are equal;
- a part whose arrays disagree in length, for a flat that is not a job of
  this run, or driven with other settings than the job's, is refused with
  the reason, and its flat stays to do.

A learner restarted on the same folder sees the shards there and hands out
only the flats that are missing.
"""

from __future__ import annotations

import io
import logging
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import CodecError, decode, encode, error_payload
from curiosity_mapper.common.transport import QueryInbox, answer

log = logging.getLogger("explorer-shards")
LEASE_S = 900.0  # a collector's flat goes to another after this (an episode takes < 1 min)
GRACE_S = 10.0  # a lease younger than this is kept even without its token (still on its way)
SHARD_FIELDS = ("fine", "coarse", "phi", "area", "replan")


@dataclass(frozen=True)
class Job:
    seed: int
    driver: str  # oracle | open


@dataclass
class _Pending:
    """The parts of one flat's shard received so far."""

    parts: int
    got: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)

    def missing(self) -> list[int]:
        return [i for i in range(self.parts) if i not in self.got]


def shard_name(seed: int) -> str:
    return f"flat_{seed}.npz"


def write_durably(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``arrays`` as a compressed npz at ``path``: written to a temporary file,
    synced, renamed over ``path`` and the folder synced, so that once this
    returns the file survives a crash, and before it a reader sees none."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(buf.getbuffer())
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class ShardStore:
    """The jobs of one collection and the shards on disk (thread-safe)."""

    def __init__(
        self,
        folder: Path,
        jobs: list[Job],
        tiny: float,
        decay: float,
        goal: float,
        merge: int = 1,
        poses: str = "truth",
        lease_s: float = LEASE_S,
        clock=time.monotonic,
    ) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.jobs = {j.seed: j for j in jobs}
        self.settings = {
            "tiny": float(tiny),
            "decay": float(decay),
            "goal": float(goal),
            "merge": int(merge),
            "poses": str(poses),
        }
        self.lease_s, self.clock = lease_s, clock
        self.leases: dict[int, tuple[str, float, float]] = {}  # seed -> (collector, until, since)
        self.pending: dict[int, _Pending] = {}
        self.done = {s for s in self.jobs if (self.folder / shard_name(s)).is_file()}
        self.received = self.duplicates = self.refused = self.reissued = self.released = 0
        self.samples = 0
        self.failure: BaseException | None = None  # what stopped serve_shards, if anything
        self._lock = threading.Lock()
        self._write = threading.Lock()  # one shard written at a time
        self.changed = threading.Condition(self._lock)

    @property
    def left(self) -> int:
        return len(self.jobs) - len(self.done)

    def finished(self) -> bool:
        with self._lock:
            return not self.left

    def next_job(self, collector: str) -> Job | None:
        """The next flat for ``collector`` (a lease), or None when every flat
        is done or leased to someone else."""
        now = self.clock()
        with self._lock:
            for seed, (who, _until, _since) in list(self.leases.items()):
                if who == collector:  # it asks again: it delivered, or it restarted
                    del self.leases[seed]
            for seed, job in self.jobs.items():  # in the jobs' order
                if seed in self.done:
                    continue
                lease = self.leases.get(seed)
                if lease is not None and lease[1] > now:
                    continue
                if lease is not None:
                    self.reissued += 1
                    log.warning("flat %d: %s's lease ran out; to %s", seed, lease[0], collector)
                self.leases[seed] = (collector, now + self.lease_s, now)
                self.pending.pop(seed, None)  # the new holder sends every part
                return job
        return None

    def release_gone(self, alive, grace_s: float = GRACE_S) -> list[int]:
        """End the leases of collectors ``alive(collector)`` says are gone
        (their token went), but none younger than ``grace_s``; the flats."""
        now = self.clock()
        with self._lock:
            gone = [
                seed
                for seed, (who, _until, since) in self.leases.items()
                if now - since > grace_s and not alive(who)
            ]
            for seed in gone:
                who = self.leases.pop(seed)[0]
                log.warning("flat %d: %s is gone; its flat goes to the next", seed, who)
                self.released += 1
        return gone

    def check(self, seed: int, driver: str, settings: dict, part: int, parts: int, arrays) -> None:
        """ValueError, with the reason, for a part that cannot be taken."""
        job = self.jobs.get(seed)
        if job is None:
            raise ValueError(f"flat {seed} is not a job of this collection")
        if driver != job.driver or settings != self.settings:
            raise ValueError(
                f"flat {seed} was driven by {driver} with {settings}; this run's job is "
                f"{job.driver} with {self.settings}"
            )
        if not 0 <= part < parts:
            raise ValueError(f"flat {seed}: part {part} of {parts}")
        lengths = {k: len(arrays[k]) for k in SHARD_FIELDS}
        if len(set(lengths.values())) != 1:
            raise ValueError(f"flat {seed}: the arrays' lengths differ: {lengths}")

    def put(
        self, seed: int, arrays: dict[str, np.ndarray], part: int = 0, parts: int = 1
    ) -> tuple[bool, list[int], int, bool]:
        """Take one part of a flat's shard: (stored, missing parts, samples of
        the stored shard, duplicate). The shard is written durably once its
        last part is in; call :meth:`check` first."""
        with self._lock:
            if seed in self.done:
                self.duplicates += part == 0  # a copy stops at its first part's stored ack
                return True, [], 0, True
            pending = self.pending.get(seed)
            if pending is None or pending.parts != parts:
                pending = self.pending[seed] = _Pending(parts)
            pending.got[part] = {k: arrays[k] for k in SHARD_FIELDS}
            missing = pending.missing()
            if missing:
                return False, missing, 0, False
            del self.pending[seed]
        whole = {k: np.concatenate([pending.got[i][k] for i in range(parts)]) for k in SHARD_FIELDS}
        with self._write:
            write_durably(self.folder / shard_name(seed), whole)
        n = len(whole["area"])
        with self._lock:
            self.leases.pop(seed, None)
            duplicate = seed in self.done  # two holders finished at once
            self.done.add(seed)
            self.duplicates += duplicate
            if not duplicate:
                self.received += 1
                self.samples += n
            self.changed.notify_all()
        return True, [], n, duplicate

    def stats(self) -> dict:
        with self._lock:
            return {
                "flats": len(self.jobs),
                "done": len(self.done),
                "received": self.received,
                "samples": self.samples,
                "duplicates": self.duplicates,
                "refused": self.refused,
                "reissued": self.reissued,  # leases that ran out
                "released": self.released,  # leases of collectors that went
                "leased": len(self.leases),
            }

    # -- the wire --------------------------------------------------------------------

    def handle(self, kind: str, payload: bytes) -> tuple[bool, bytes]:
        """(ok, reply) for one query on the jobs or the shards key. A failure
        to write (a full disk) is not the asker's: it is raised."""
        try:
            if kind == "jobs":
                msg = decode(payload, expect="explorer.job_query")
                job = self.next_job(f"{msg['actor']}/{msg['incarnation']}")
                if job is None:
                    with self._lock:
                        left = self.left
                    return True, encode("explorer.no_job", finished=left == 0, left=left)
                return True, encode(
                    "explorer.job", seed=job.seed, driver=job.driver, **self.settings
                )
            msg = decode(payload, expect="explorer.shard")
            arrays = {k: msg[k] for k in SHARD_FIELDS}
            settings = {k: msg[k] for k in self.settings}
            self.check(msg["seed"], msg["driver"], settings, msg["part"], msg["parts"], arrays)
        except (CodecError, ValueError) as exc:
            with self._lock:
                self.refused += 1
            log.error("refused a %s query: %s", kind, exc)
            return False, error_payload(str(exc))
        stored, missing, n, duplicate = self.put(msg["seed"], arrays, msg["part"], msg["parts"])
        with self._lock:
            left = self.left
        return True, encode(
            "explorer.shard_ack",
            seed=msg["seed"],
            stored=stored,
            missing=missing,
            samples=n,
            duplicate=duplicate,
            left=left,
        )


def serve_shards(
    session, ns: str, store: ShardStore, stop: threading.Event, grace_s: float = GRACE_S
) -> None:
    """Answer the jobs and shards queries on ``session`` until ``stop``
    (Zenoh's threads only enqueue; answers come from this one), and end the
    leases of collectors whose liveliness token went. What stops it early
    (a shard it could not write) is kept in ``store.failure``."""
    from curiosity_mapper.common.presence import LiveIncarnations

    live = LiveIncarnations(session, ns, "actor")

    def alive(collector: str) -> bool:
        ident, _, incarnation = collector.partition("/")
        return live.holds(ident, incarnation)

    inbox = QueryInbox(maxsize=256)
    queryables = [
        session.declare_queryable(keys.explorer_jobs(ns), inbox.callback("jobs")),
        session.declare_queryable(keys.explorer_shards(ns), inbox.callback("shards")),
    ]
    checked = time.monotonic()
    try:
        while not stop.is_set():
            if time.monotonic() - checked > 1.0:
                store.release_gone(alive, grace_s)
                checked = time.monotonic()
            item = inbox.take(timeout=0.2)
            if item is None:
                continue
            kind, query, payload = item
            ok, reply = store.handle(kind, payload)
            answer(query, ok, reply)
            del item, query  # dropping the query sends its final reply: the asker stops waiting
    except Exception as exc:  # its thread ends; the owner reads store.failure
        store.failure = exc
        log.exception("the explorer learner stopped serving")
    finally:
        for q in queryables:
            q.undeclare()
        live.close()
        with store.changed:
            store.changed.notify_all()
