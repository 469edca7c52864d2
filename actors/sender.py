"""Reliable, batched transition delivery from an actor to the learner.

The env loop appends transitions; full batches get a per-actor sequence number
and wait in a bounded queue. A sender thread keeps up to ``window`` batches in
flight as Zenoh queries to the learner's ingest queryable and drops a batch
only when the learner acknowledged its sequence number. No reply (learner
gone, link cut) means the batch is sent again later, in order; the learner
acknowledges duplicates without inserting them twice. When the queue is full
the env loop waits (backpressure) instead of dropping anything.

:class:`QueueTransitionSink` is the same sink in one process (``train
--serial``, tests): identical batches, the same encoded bytes, handed to a
queue that the learner's ingest drains.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
import uuid
from collections import deque

import numpy as np
import zenoh

from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import CodecError, decode, encode
from curiosity_mapper.common.interfaces import SinkStats, TransitionSink

log = logging.getLogger("sender")


class BatchBuilder:
    """Transitions gathered into ``transitions`` messages of one actor
    incarnation, numbered from ``first_seq``."""

    def __init__(
        self,
        actor_id: str,
        obs_dim: int,
        batch_size: int,
        first_seq: int = 0,
        spec: dict | None = None,
        incarnation: str | None = None,
    ) -> None:
        self.actor_id, self.batch_size, self.spec = actor_id, batch_size, spec
        self._obs = np.zeros((batch_size, obs_dim), np.float32)
        self._next = np.zeros((batch_size, obs_dim), np.float32)
        self._act = np.zeros((batch_size, 2), np.float32)
        self._rew = np.zeros(batch_size, np.float32)
        self._term = np.zeros(batch_size, np.float32)
        self._end = np.zeros(batch_size, np.float32)
        self._n = 0
        self._version = 0
        self._episodes: list[dict] = []
        self.seq = first_seq
        self.incarnation = incarnation or uuid.uuid4().hex[:16]

    def add(self, obs, action, reward, next_obs, terminated, policy_version, episode_end) -> bool:
        """Append one step; True when the batch is full."""
        i = self._n
        self._obs[i], self._act[i], self._rew[i] = obs, action, reward
        self._next[i], self._term[i] = next_obs, float(terminated)
        self._end[i] = float(terminated if episode_end is None else episode_end)
        self._version = policy_version
        self._n += 1
        return self._n == self.batch_size

    def add_episode(self, summary: dict) -> None:
        self._episodes.append(summary)

    @property
    def pending(self) -> bool:
        return bool(self._n or self._episodes)

    def seal(self) -> tuple[int, bytes, int]:
        """(seq, encoded batch, transitions in it); the builder starts the next."""
        n = self._n
        extra = {"spec": self.spec} if self.spec is not None else {}
        payload = encode(
            "transitions",
            actor=self.actor_id,
            incarnation=self.incarnation,
            seq=self.seq,
            policy_version=self._version,
            obs=self._obs[:n],
            action=self._act[:n],
            reward=self._rew[:n],
            next_obs=self._next[:n],
            terminated=self._term[:n],
            episode_end=self._end[:n],
            episodes=self._episodes,
            **extra,
        )
        sealed = (self.seq, payload, n)
        self.seq += 1
        self._n = 0
        self._episodes = []
        return sealed

    def leaving(self) -> bytes:
        return encode("leaving", actor=self.actor_id, incarnation=self.incarnation)


class BatchedSink(TransitionSink):
    """A sink that gathers steps into :class:`BatchBuilder` batches and hands
    each full one to :meth:`_seal` (a queue, or the Zenoh send window)."""

    batches: BatchBuilder

    def add(
        self,
        obs,
        action,
        reward,
        next_obs,
        terminated: bool,
        policy_version: int,
        episode_end: bool | None = None,
    ) -> None:
        """One step; ``episode_end`` (default: ``terminated``) marks the last step of
        an episode, truncated ones included."""
        if self.batches.add(obs, action, reward, next_obs, terminated, policy_version, episode_end):
            self._seal()

    def add_episode(self, summary: dict) -> None:
        """Episode summaries ride with the next batch (reliably, in order)."""
        self.batches.add_episode(summary)

    def flush(self) -> None:
        """Seal a partial batch (or pending episode summaries) now."""
        if self.batches.pending:
            self._seal()

    def _seal(self) -> None:
        raise NotImplementedError


class QueueTransitionSink(BatchedSink):
    """Batches into a queue in this process, for a learner that drains it with
    ``Ingest.handle`` (the serial runner): nothing is lost in a queue, so a
    batch counts as delivered once it is in."""

    def __init__(
        self,
        actor_id: str,
        obs_dim: int,
        out: queue.Queue,
        batch_size: int = 64,
        spec: dict | None = None,
    ) -> None:
        self.batches = BatchBuilder(actor_id, obs_dim, batch_size, spec=spec)
        self.out = out
        self.stats = SinkStats()

    def _seal(self) -> None:
        _seq, payload, n = self.batches.seal()
        self.out.put(payload)
        self.stats.sends += 1
        self.stats.acked_batches += 1
        self.stats.acked_transitions += n

    def close(self, timeout: float = 0.0, limit: float | None = None) -> bool:
        self.flush()
        self.out.put(self.batches.leaving())
        return True


class TransitionSender(BatchedSink):
    def __init__(
        self,
        session: zenoh.Session,
        namespace: str,
        actor_id: str,
        obs_dim: int,
        batch_size: int = 64,
        max_queued: int = 256,
        window: int = 8,
        ack_timeout: float = 5.0,
        first_seq: int = 0,
        give_up: threading.Event | None = None,
        spec: dict | None = None,
        incarnation: str | None = None,
    ) -> None:
        self.session, self.actor_id = session, actor_id
        self.key = keys.learner_ingest(namespace)
        self.batch_size, self.max_queued, self.window = batch_size, max_queued, window
        self.ack_timeout = ack_timeout
        self.batches = BatchBuilder(actor_id, obs_dim, batch_size, first_seq, spec, incarnation)
        self.incarnation = self.batches.incarnation
        self.stats = SinkStats()
        self._said_leaving = False
        self._expected: int | None = None  # the batch a 'resend' reply said it waits for
        self._queue: deque[tuple[int, bytes, int]] = deque()  # (seq, payload, transitions)
        self._cv = threading.Condition()
        self._stop = threading.Event()
        # The owner's stop: a full queue no longer holds the env loop once it is set.
        self._give_up = give_up or threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"sender-{actor_id}", daemon=True)
        self._thread.start()

    # -- producer side (env loop): add / add_episode / flush from BatchedSink --

    def _seal(self) -> None:
        seq, payload, n = self.batches.seal()
        with self._cv:
            t0 = time.monotonic()
            while (
                len(self._queue) >= self.max_queued
                and not self._stop.is_set()
                and not self._give_up.is_set()
            ):
                self._cv.wait(0.5)  # backpressure: wait for acks, drop nothing
            self.stats.blocked_s += time.monotonic() - t0
            self._queue.append((seq, payload, n))
            self._cv.notify_all()

    @property
    def unacked(self) -> int:
        with self._cv:
            return len(self._queue)

    @property
    def unacked_transitions(self) -> int:
        with self._cv:
            return sum(n for _, _, n in self._queue)

    def drain(self, timeout: float, limit: float | None = None) -> bool:
        """Flush and wait until every batch is acknowledged. Gives up after
        ``timeout`` seconds without a single acknowledgement (a learner that
        holds acks back to pace the actors is still making progress), or after
        ``limit`` seconds in all."""
        end = time.monotonic() + limit if limit is not None else float("inf")
        self.flush()
        self._say_leaving(min(2.0, max(end - time.monotonic(), 0.1)))
        with self._cv:
            left, deadline = len(self._queue), min(time.monotonic() + timeout, end)
            while self._queue and time.monotonic() < deadline:
                self._cv.wait(0.1)
                if len(self._queue) < left:
                    left, deadline = len(self._queue), min(time.monotonic() + timeout, end)
            return not self._queue

    def _say_leaving(self, timeout: float = 2.0) -> None:
        """Tell the learner this incarnation only flushes now (best effort:
        without it the flush is merely paced)."""
        if self._said_leaving:
            return
        self._said_leaving = True
        payload = self.batches.leaving()
        try:
            for _ in self.session.get(self.key, payload=payload, timeout=timeout):
                pass
        except zenoh.ZError as exc:
            log.warning("%s: could not tell the learner it is leaving: %s", self.actor_id, exc)

    def close(self, timeout: float = 10.0, limit: float | None = None) -> bool:
        """Drain (see :meth:`drain`), then stop the sender thread. Batches
        still unacknowledged are dropped with this process (not spooled): the
        learner never acknowledged them, so it promised nothing about them."""
        done = self.drain(timeout, limit)
        self._stop.set()
        with self._cv:
            self._cv.notify_all()
        self._thread.join(timeout=0.5 if limit is not None else 5.0)
        if not done:
            log.warning(
                "%s: stopping with %d batches (%d env steps) the learner never acknowledged: "
                "dropped, not spooled",
                self.actor_id,
                self.unacked,
                self.unacked_transitions,
            )
        return done

    # -- sender thread -------------------------------------------------------------

    def _run(self) -> None:
        in_flight: dict[int, tuple[object, float]] = {}  # seq -> (reply handler, sent at)
        backoff = 0.05
        while not self._stop.is_set():
            with self._cv:
                pending = list(self._queue)[: self.window]
                if not pending:
                    self._cv.wait(0.1)
                    continue
            for seq, payload, _ in pending:
                if seq not in in_flight:
                    in_flight[seq] = (self._send(payload), time.monotonic())
            progressed = retried = early = False
            for seq, _payload, n in pending:
                handler, sent = in_flight[seq]
                outcome = self._poll(handler)
                if outcome is None and time.monotonic() - sent > self.ack_timeout + 1.0:
                    # Past its timeout and still open: a query to a learner killed
                    # mid-answer was seen to stay open for good (the actor then
                    # waited forever on a full queue). Ask again.
                    outcome = "retry"
                if outcome is None:
                    continue
                progressed = True
                del in_flight[seq]
                if outcome == "ack":
                    self._pop(seq, n)
                    backoff = 0.05
                elif outcome == "rejected":
                    self.stats.rejected_batches += 1
                    self._pop(seq, 0)
                elif outcome == "early":
                    self.stats.resends += 1  # sent again soon, no backoff: the link works
                    early = True
                else:  # no answer: send it again
                    self.stats.resends += 1
                    retried = True
            if self._expected is not None:
                # The learner waits for this one: its query (to a learner that was
                # killed) may be open for good, so send it again now.
                in_flight.pop(self._expected, None)
                self._expected = None
            if retried:
                # One wait a pass, not one per batch: a window of batches to a
                # killed learner, each sleeping its own backoff, took up to 16 s
                # to be sent again to the learner that replaced it.
                time.sleep(backoff)
                backoff = min(backoff * 2, 2.0)
            elif early:
                time.sleep(0.01)  # the awaited batch goes first
            elif not progressed:
                time.sleep(0.0005)

    def _send(self, payload: bytes):
        self.stats.sends += 1
        return self.session.get(self.key, payload=payload, timeout=self.ack_timeout)

    def _poll(self, handler) -> str | None:
        """'ack', 'rejected', 'retry' (no answer), 'early' (an earlier batch is
        awaited), or None (still waiting)."""
        try:
            reply = handler.try_recv()
        except zenoh.ZError:
            return "retry"  # the query ended without a reply
        if reply is None:
            return None
        if reply.ok is None:
            try:
                msg = decode(reply.err.payload, expect=("error", "resend"))
                if msg.kind == "resend":  # an earlier batch is still on its way
                    self._expected = msg["expected"]
                    return "early"
                reason = msg["reason"]
            except CodecError:
                # Not the learner's refusal but the network's (e.g. no route to
                # the queryable any more): keep the batch and try again.
                return "retry"
            log.error("%s: learner refused a batch: %s", self.actor_id, reason)
            return "rejected"
        try:
            decode(reply.ok.payload, expect="ack")
        except CodecError as exc:
            log.error("%s: bad ack (%s); resending", self.actor_id, exc)
            return "retry"
        return "ack"

    def _pop(self, seq: int, n: int) -> None:
        with self._cv:
            for i, item in enumerate(self._queue):
                if item[0] == seq:
                    del self._queue[i]
                    break
            self._cv.notify_all()
        if n:
            self.stats.acked_batches += 1
            self.stats.acked_transitions += n
