"""``curiosity-mapper learner``: the DDPG learner as its own process.

Zenoh wiring: a queryable at ``<ns>/learner/ingest`` takes transition batches
and answers with acks; a queryable at ``<ns>/learner/weights_query`` answers
with the newest weights; versioned weights are published on
``<ns>/learner/weights`` every ``publish_every`` updates; telemetry goes to
``<ns>/learner/status``. Callbacks only enqueue; an ingestion thread decodes
and inserts; the main thread runs the update loop. The learner itself
(``learner/learner.py``) knows nothing of Zenoh.
"""

from __future__ import annotations

import logging
import os
import threading
import time

from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import encode
from curiosity_mapper.common.presence import LiveIncarnations, claim, ensure_free
from curiosity_mapper.common.process import serve_role
from curiosity_mapper.common.signing import WeightsSigner
from curiosity_mapper.common.transport import QueryInbox, ZenohOptions, answer, open_session
from curiosity_mapper.learner.learner import Learner, LearnerConfig

log = logging.getLogger("learner")
PASS_QUERIES = 64  # queries served per pass of the ingestion thread, then one log sync


class HeldAcks:
    """Batches whose acks the insert-side rate limiter holds, oldest first.

    A batch is held when the actors lead the learner too far; it is inserted
    and acknowledged once they do not, or once the learner has sampled
    nothing for ``max_delay`` seconds (the limiter paces, it never stalls
    anyone). While the learner does sample, a batch waits as long as the lead
    says: a cap on each wait would let fast actors through at (in-flight
    batches / cap) whatever the learner does (measured: two known-pose actors
    at 183 env steps/s against a learner at 16 updates/s, a replay ratio a
    tenth of the configured one). Batches of one actor stay in order:
    while one of its batches is held, its later ones queue behind it. Leaving
    actors and resends of inserted batches are never held (see
    :meth:`Ingest.may_pace`); a resend of a batch still held takes the place
    of the query its actor gave up on."""

    def __init__(self, learner: Learner, max_delay: float) -> None:
        self.learner, self.max_delay = learner, max_delay
        self.items: list[tuple[float, str, object, object]] = []  # (since, actor, query, msg)
        self._samples, self._progress = learner.limiter.samples, time.monotonic()
        # The samples count at the last full pass, and whether anything else
        # changed since (a batch offered or served): without either, no held
        # batch can have become free, and release() returns at once. (The
        # full pass every 5 ms cost the learner a third of its CPU, measured
        # with two known-pose actors held back: 26 updates/s against 41.)
        self._passed_at: int | None = None
        self.changed = True
        self.requeried = 0  # held batches sent again by their actor (one copy kept)

    def stalled(self, now: float) -> bool:
        """True when the learner has sampled nothing for ``max_delay`` s."""
        if self.learner.limiter.samples != self._samples:
            self._samples, self._progress = self.learner.limiter.samples, now
        return now - self._progress >= self.max_delay

    def __bool__(self) -> bool:
        return bool(self.items)

    def _allowed(self) -> bool:
        return self.learner.limiter.insert_allowed(self.learner.replay.inserted)

    def offer(self, query, msg) -> bool:
        """Hold the batch if it must wait; False: serve it now."""
        if msg.kind != "transitions":
            return False
        if self.learner.ingest.is_resend(msg):
            return False  # only its ack is repeated: order does not matter
        actor = msg["actor"]
        self.changed = True
        for i, (since, a, _, m) in enumerate(self.items):
            if a == actor and (m["incarnation"], m["seq"]) == (msg["incarnation"], msg["seq"]):
                # The actor's ack timeout ran out while this batch was held, and
                # it sent the batch again: answer the live query, keep one copy
                # (holding both made the second a duplicate, ~1,650 a run).
                self.items[i] = (since, a, query, m)
                self.requeried += 1
                return True
        waiting = any(a == actor for _, a, _, _ in self.items)
        if not waiting and (self._allowed() or not self.learner.ingest.may_pace(msg)):
            return False
        self.items.append((time.monotonic(), actor, query, msg))
        return True

    def release(self, force: bool = False) -> list:
        """Serve every held batch that may go now: [(query, ok, reply)]."""
        if not self.items:
            return []
        now = time.monotonic()
        stalled = self.stalled(now)
        samples = self.learner.limiter.samples
        if not (force or stalled or self.changed or samples != self._passed_at):
            return []
        self._passed_at, self.changed = samples, False
        out, blocked, keep = [], set(), []
        for since, actor, query, msg in self.items:
            go = actor not in blocked and (
                force
                or (stalled and now - since >= self.max_delay)
                or self._allowed()
                or not self.learner.ingest.may_pace(msg)
            )
            if go:
                self.learner.limiter.insert_waited_s += now - since
                out.append((query, *self.learner.ingest.serve(msg, sync=False)))
            else:
                blocked.add(actor)
                keep.append((since, actor, query, msg))
        self.items = keep
        return out


class LearnerService:
    """The learner process's parts around :class:`Learner`: the inbox its
    queryables fill, the acks the rate limiter holds, the weights signer,
    and the thread that answers queries."""

    def __init__(self, learner: Learner, cfg: LearnerConfig, ns: str, stop: threading.Event):
        self.learner, self.cfg, self.ns, self.stop = learner, cfg, ns, stop
        self.inbox = QueryInbox(maxsize=4096)  # a dropped query: the actor sends again
        self.held = HeldAcks(learner, cfg.replay.max_ack_delay)
        self.signer = WeightsSigner(cfg.sign_key) if cfg.sign_key else None

    def sign(self, payload: bytes) -> bytes | None:
        return self.signer.sign(self.ns, payload) if self.signer is not None else None

    def publish_weights(self, pub) -> None:
        payload = self.learner.weights_payload()
        pub.put(payload, attachment=self.sign(payload))

    def ingestion(self) -> None:
        """Backpressure without head-of-line blocking: a batch whose ack the
        rate limiter holds waits in ``held`` (in order per actor) while the
        thread goes on serving everyone else: a leaving actor's flush,
        resends, the weights query.

        Group commit: one pass serves what the inbox holds (up to
        ``PASS_QUERIES``), syncs the write-ahead log once, then answers; so
        no ack leaves before its batch is on disk, at one fdatasync a pass."""
        learner, inbox, held, stop = self.learner, self.inbox, self.held, self.stop
        while not stop.is_set() or not inbox.empty() or held:
            replies = held.release(force=stop.is_set())
            taken = inbox.take(timeout=0.005 if held or replies else 0.1)
            while taken is not None:
                replies.extend(self._serve(*taken))
                del taken
                if len(replies) >= PASS_QUERIES or inbox.empty():
                    break
                taken = inbox.take(timeout=0)
            if not replies:
                continue
            if learner.ready:
                learner.ingest.sync()
            for query, ok, reply, *attachment in replies:
                answer(query, ok, reply, *attachment)
            del replies, query

    def _serve(self, kind: str, query, payload: bytes) -> list[tuple]:
        """Serve one query: its reply, or none when its ack is held."""
        learner, held = self.learner, self.held
        if kind == "weights":
            ok, reply = learner.weights_reply(payload)
            return [(query, ok, reply, self.sign(reply) if ok else None)]
        msg, error = learner.parse_ingest(payload)
        if msg is None:
            return [(query, False, error)]
        if held.offer(query, msg):
            return []
        held.changed = True  # e.g. a leaving actor's held batches go now
        return [(query, *learner.ingest.serve(msg, sync=False))]

    def status(self, rate: float) -> dict:
        """The status message, with the same figures as metric scalars."""
        learner = self.learner
        st = learner.status(rate)
        st["dropped_requests"] = self.inbox.dropped
        st["held_requeried"] = self.held.requeried
        if learner.ready:
            learner.metrics.scalars(
                learner.ddpg.updates,
                {
                    "perf/updates_per_s": rate,
                    "replay/size": st["replay_size"],
                    "replay/samples_per_insert": st["samples_per_insert"],
                    "charts/policy_version": learner.version,
                    **learner.last_losses,
                },
            )
        return st

    def train(self, weights_pub, status_pub) -> None:
        """Updates until the budget or the stop, publishing weights and status."""
        learner, cfg = self.learner, self.cfg
        if learner.ready:
            self.publish_weights(weights_pub)
        last_status, last_updates = time.monotonic(), 0
        while not self.stop.is_set():
            if learner.train_step(wait=0.05):
                self.publish_weights(weights_pub)
            if learner.done():
                break
            learner.record_episodes()
            now = time.monotonic()
            if now - last_status >= cfg.status_every:
                updates = learner.ddpg.updates if learner.ready else 0
                st = self.status((updates - last_updates) / (now - last_status))
                status_pub.put(encode("status", role="learner", id="learner", stats=st))
                last_status, last_updates = now, updates


def serve(
    cfg: LearnerConfig,
    zopts: ZenohOptions,
    stop: threading.Event | None = None,
    provenance: dict | None = None,
) -> dict:
    stop = stop or threading.Event()
    learner = Learner(cfg, provenance=provenance)
    ns = zopts.namespace
    service = LearnerService(learner, cfg, ns, stop)
    with open_session(zopts, stop=stop) as session:
        import zenoh

        ensure_free(session, ns, "learner", "learner")  # one learner per namespace
        live = LiveIncarnations(session, ns, "actor")
        learner.is_live = live.holds
        inbox = service.inbox
        ingest_q = session.declare_queryable(keys.learner_ingest(ns), inbox.callback("ingest"))
        weights_q = session.declare_queryable(
            keys.learner_weights_query(ns), inbox.callback("weights")
        )
        weights_pub = session.declare_publisher(
            keys.learner_weights(ns),
            reliability=zenoh.Reliability.RELIABLE,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        status_pub = session.declare_publisher(
            keys.learner_status(ns), congestion_control=zenoh.CongestionControl.DROP
        )
        # The token once it serves (queries wait in the inbox until the
        # worker starts; a learner that loses the claim answers none).
        token, _ = claim(session, ns, "learner", "learner")
        worker = threading.Thread(target=service.ingestion, name="ingestion", daemon=True)
        worker.start()
        log.info(
            "learner up (pid %d, namespace %s, device %s, out %s)",
            os.getpid(),
            ns,
            learner.device,
            learner.out,
        )
        service.train(weights_pub, status_pub)
        stop.set()
        worker.join(timeout=10)
        summary = learner.finish()
        summary["held_requeried"] = service.held.requeried
        token.undeclare()
        live.close()
        for entity in (ingest_q, weights_q, weights_pub, status_pub):
            entity.undeclare()
        learner.close()
        log.info("learner stopped: %s", summary)
        return summary


def main(cfg: LearnerConfig, zopts: ZenohOptions, provenance: dict | None = None) -> None:
    """Run until SIGINT/SIGTERM; ``provenance`` (the configuration the run was
    started from, the code's version) goes into every file it writes."""
    serve_role(lambda stop: serve(cfg, zopts, stop, provenance))
