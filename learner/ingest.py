"""The learner's side of transition delivery: validate, de-duplicate, insert, ack.

Per actor it tracks the next expected batch sequence number and takes the
batches in that order: an older number is a resend of something already
inserted (acknowledged again, not inserted); a newer one came before an
earlier batch that is still on its way (a resend to a restarted learner
overtaken by a fresh batch): it is answered with ``resend`` and taken when
its turn comes. (Accepting it and counting a gap, as this did before, turned
the late batch into a 'duplicate' that was acknowledged and never inserted.)
A batch refused at its turn takes its number with it, so the next can follow.

With a write-ahead log (learner/wal.py) every batch that takes a number is
appended to it first, and its ack waits for the log's sync. A learner resumed
without a log skips the numbers it had acknowledged and lost, and counts them
as ``lost``: its own loss, apart from ``gaps`` (batches skipped on the wire,
which in-order delivery leaves at 0).
Every refusal says why and is counted; a refused batch never touches the
replay buffer. Accepted steps go through the actor's n-step window
(learner/nstep.py) on their way in: with n > 1 a step reaches the replay once
n - 1 more steps of its episode arrived, or its episode ended.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from curiosity_mapper.common.codec import CodecError, check_fields, decode, encode, error_payload
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.keys import check_id
from curiosity_mapper.common.spec import EnvironmentSpec
from curiosity_mapper.learner.nstep import NStepWindow
from curiosity_mapper.learner.replay import ReplayBuffer

log = logging.getLogger("ingest")
MAX_BATCH = 4096
ORIGIN_BITS = 40  # a replay row's origin: actor ordinal << 40 | the actor's step number


@dataclass
class ActorLedger:
    incarnation: str = ""
    next_seq: int = 0
    received: int = 0  # transitions inserted
    batches: int = 0
    duplicates: int = 0
    gaps: int = 0  # batches that never arrived (lost on the wire)
    lost: int = 0  # batches acknowledged, then lost by a learner resumed without a log
    early: int = 0  # batches that came before an earlier one: told to come again
    refused: int = 0  # batches refused at their turn (their numbers are used up)
    ordinal: int = -1  # this actor's number in the replay's origin column
    unlogged_resume: bool = False  # resumed without a log: the next gap is the learner's
    last_version: int = -1
    max_lag: int = 0
    leaving: str = ""  # the incarnation that said it only flushes now
    window: NStepWindow | None = None  # steps waiting for their n-step return


@dataclass
class IngestStats:
    rejected: int = 0
    last_rejection: str = ""
    actors: dict[str, ActorLedger] = field(default_factory=lambda: defaultdict(ActorLedger))


class Early(Exception):
    """A batch that came before an earlier one of its actor: answered with
    ``reply`` (a ``resend``), neither inserted nor acknowledged."""

    def __init__(self, reply: bytes) -> None:
        super().__init__("early batch")
        self.reply = reply


class Ingest:
    def __init__(
        self,
        replay: ReplayBuffer,
        obs_dim: int,
        current_version=lambda: 0,
        n_step: int = 1,
        gamma: float = 0.99,
        spec: EnvironmentSpec | None = None,
        is_live=None,
    ) -> None:
        self.replay, self.obs_dim, self.spec = replay, obs_dim, spec
        self.n_step, self.gamma = n_step, gamma
        self.current_version = current_version
        self.stats = IngestStats()
        # Whether (actor id, incarnation) is a live process (the learner
        # service watches the actors' liveliness tokens; alone: unknown).
        self.is_live = is_live or (lambda actor, incarnation: False)
        self.episodes: list[dict] = []  # drained by the learner loop
        self.wal = None  # the write-ahead log (learner/wal.py), when acks are durable
        self._lock = threading.Lock()

    def handle(self, payload, hold=None) -> tuple[bool, bytes]:
        """Serve one ingest request. ``hold()`` (the insert-side rate limiter)
        runs between validation and insertion, except for an actor that said
        it is leaving: pacing a flush only delays a clean stop."""
        msg, error = self.parse(payload)
        if msg is None:
            return False, error
        if hold is not None and msg.kind == "transitions" and self.may_pace(msg):
            hold()
        return self.serve(msg)

    def parse(self, payload):
        """(message, None) or (None, error reply) for a refused payload."""
        try:
            msg = decode(payload, expect=("transitions", "leaving"))
        except CodecError as exc:
            return None, self._refuse(exc)
        msg.raw = bytes(payload)  # what the write-ahead log keeps
        return msg, None

    def serve(self, msg, sync: bool = True) -> tuple[bool, bytes]:
        """Insert (or mark leaving) a parsed message: (ok, reply). With a
        write-ahead log the reply may go out only once :meth:`sync` ran:
        ``sync=False`` leaves that to the caller (one sync for many batches)."""
        try:
            if msg.kind == "leaving":
                return True, self._leaving(msg)
            reply = self._insert(msg)
        except Early as early:
            return False, early.reply
        except (CodecError, ValueError) as exc:
            return False, self._refuse(exc)
        if sync:
            self.sync()
        return True, reply

    def sync(self) -> None:
        """Make every batch accepted so far durable (before its ack goes out)."""
        if self.wal is not None:
            self.wal.sync()

    def replay_logged(self, payload: bytes, where: str) -> int:
        """Insert a batch the write-ahead log kept (resume); its transitions.
        A record that is not a batch this ledger would take is an error naming
        ``where``: the log does not belong after the checkpoint."""
        msg, _ = self.parse(payload)
        if msg is None or msg.kind != "transitions":
            raise ConfigError(f"{where}: a log record that is not a transitions batch")
        if self.is_resend(msg):
            raise ConfigError(
                f"{where}: batch {msg['seq']} of actor {msg['actor']} is in the checkpoint "
                "already: this log does not follow the checkpoint resumed from"
            )
        try:
            self._insert(msg, log_it=False)
        except Early as exc:
            raise ConfigError(
                f"{where}: batch {msg['seq']} of actor {msg['actor']} is out of order in "
                "the log: it does not follow the checkpoint resumed from"
            ) from exc
        except (CodecError, ValueError):
            return 0  # refused when it came, refused again: it took its number
        return len(msg["reward"])

    def may_pace(self, msg) -> bool:
        """Whether the rate limiter may hold this batch's ack: not for an actor
        that is leaving (it only flushes) and not for a resend of a batch that
        is in already (its ack only repeats)."""
        return not self.is_resend(msg) and not self.is_leaving(msg)

    def _ledger(self, msg):
        ledger = self.stats.actors.get(msg["actor"])
        return ledger if ledger is not None and ledger.incarnation == msg["incarnation"] else None

    def is_resend(self, msg) -> bool:
        with self._lock:
            ledger = self._ledger(msg)
            return ledger is not None and msg["seq"] < ledger.next_seq

    def is_leaving(self, msg) -> bool:
        with self._lock:
            ledger = self._ledger(msg)
            return ledger is not None and ledger.leaving == msg["incarnation"]

    def _refuse(self, exc: Exception) -> bytes:
        with self._lock:
            self.stats.rejected += 1
            self.stats.last_rejection = str(exc)[:300]
        return error_payload(str(exc))

    def _leaving(self, msg) -> bytes:
        actor = check_id(msg["actor"], "actor id")
        with self._lock:
            self.stats.actors[actor].leaving = msg["incarnation"]
        return encode("ok", detail=f"{actor} flushing")

    def _insert(self, msg, log_it: bool = True) -> bytes:
        actor = check_id(msg["actor"], "actor id")
        try:
            end, episodes = self._checked(msg, actor)
        except ValueError:
            self._refused_in_turn(msg, actor, log_it)
            raise
        obs, nxt = msg["obs"], msg["next_obs"]
        act, rew, term = msg["action"], msg["reward"], msg["terminated"]
        n, seq = len(rew), msg["seq"]
        with self._lock:
            ledger = self.stats.actors[actor]
            if msg["incarnation"] != ledger.incarnation:
                self._new_incarnation(ledger, actor, msg["incarnation"])
            if seq < ledger.next_seq:
                ledger.duplicates += 1
                return encode("ack", actor=actor, seq=seq, duplicate=True, received=ledger.received)
            if seq > ledger.next_seq:
                if not ledger.unlogged_resume:
                    self._early(ledger, actor, seq)
                self._lost(ledger, actor, seq)
                # the steps on either side of a gap are not consecutive: no return spans it
                self._flush_window(ledger)
            ledger.unlogged_resume = False
            if log_it and self.wal is not None:
                self.wal.append(msg.raw)  # before the replay: what is in is on record
            if ledger.ordinal < 0:
                ledger.ordinal = sum(1 for l in self.stats.actors.values() if l.ordinal >= 0)
            if n:
                if ledger.window is None:
                    ledger.window = NStepWindow(self.n_step, self.gamma)
                origin = (ledger.ordinal << ORIGIN_BITS) + ledger.received + np.arange(n)
                ready = ledger.window.push(obs, act, rew, nxt, term, end, origin)
                if len(ready[2]):
                    self.replay.add_batch(*ready)
            ledger.next_seq = seq + 1
            ledger.received += n
            ledger.batches += 1
            ledger.last_version = msg["policy_version"]
            ledger.max_lag = max(ledger.max_lag, self.current_version() - msg["policy_version"])
            self.episodes.extend(episodes)
            return encode("ack", actor=actor, seq=seq, duplicate=False, received=ledger.received)

    def _checked(self, msg, actor: str) -> tuple[np.ndarray, list[dict]]:
        """(episode_end, episode summaries) of a batch whose every part is
        consistent, else a ValueError that says which is not."""
        obs, nxt = msg["obs"], msg["next_obs"]
        act, rew, term = msg["action"], msg["reward"], msg["terminated"]
        n = len(rew)
        if self.spec is not None and msg.get("spec") is not None:
            self.spec.check(
                EnvironmentSpec.from_dict(msg["spec"]),
                "the learner's networks",
                f"actor {actor}'s env",
            )
        if n > MAX_BATCH:
            raise ValueError(f"batch of {n} transitions exceeds {MAX_BATCH}")
        if obs.shape != (n, self.obs_dim) or nxt.shape != (n, self.obs_dim):
            raise ValueError(
                f"observations must be ({n}, {self.obs_dim}), got {obs.shape} and {nxt.shape}"
            )
        if act.shape != (n, 2) or term.shape != (n,):
            raise ValueError(f"actions must be ({n}, 2) and terminated ({n},)")
        if not np.isin(term, (0.0, 1.0)).all():
            raise ValueError("terminated must be 0 or 1")
        end = msg.get("episode_end")
        if end is None:
            if self.n_step > 1 and n:
                raise ValueError(
                    f"this learner uses {self.n_step}-step returns and needs episode_end "
                    "with every batch (an actor from an older version?)"
                )
            end = term
        elif end.shape != (n,) or not np.isin(end, (0.0, 1.0)).all():
            raise ValueError(f"episode_end must be ({n},) of 0 or 1")
        elif (term > end).any():
            raise ValueError("a terminated step must also end its episode")
        episodes = [check_fields("episode", e) for e in msg.get("episodes", [])]
        for e in episodes:
            if not all(math.isfinite(e[k]) for k in ("completeness", "length_m", "return")):
                raise ValueError("episode summary with a non-finite value")
        if msg["seq"] < 0:
            raise ValueError(f"negative sequence number {msg['seq']}")
        return end, episodes

    def _early(self, ledger: ActorLedger, actor: str, seq: int) -> None:
        """Batch ``seq`` came before ``next_seq`` (the lock held): it waits its turn."""
        if not ledger.early:
            log.warning(
                "actor %s: batch %d came before batch %d, which is still on its way: "
                "asked to send it again (later ones of this actor are only counted)",
                actor, seq, ledger.next_seq,
            )  # fmt: skip
        ledger.early += 1
        raise Early(encode("resend", actor=actor, seq=seq, expected=ledger.next_seq))

    def _lost(self, ledger: ActorLedger, actor: str, seq: int) -> None:
        """A learner resumed without a write-ahead log acknowledged the batches
        before ``seq`` and lost them with its restart (the lock held)."""
        missing = seq - ledger.next_seq
        ledger.lost += missing
        log.warning(
            "actor %s: %d acknowledged batches (%d..%d) were lost with the learner's "
            "restart (no write-ahead log)",
            actor, missing, ledger.next_seq, seq - 1,
        )  # fmt: skip

    def _refused_in_turn(self, msg, actor: str, log_it: bool) -> None:
        """A batch refused at its turn uses its number up (its actor drops it
        and goes on with the next), on record like an accepted one."""
        with self._lock:
            if msg["seq"] < 0 or (actor not in self.stats.actors and msg["seq"] != 0):
                return
            ledger = self.stats.actors[actor]  # an actor's first batch refused: it starts here
            if ledger.incarnation != msg["incarnation"]:
                if msg["seq"] != 0:
                    return
                try:
                    self._new_incarnation(ledger, actor, msg["incarnation"])
                except ValueError:
                    return
            if msg["seq"] != ledger.next_seq:
                return
            if log_it and self.wal is not None:
                self.wal.append(msg.raw)
            ledger.next_seq += 1
            ledger.refused += 1

    def _new_incarnation(self, ledger: ActorLedger, actor: str, incarnation) -> None:
        """A batch from another process under this id (the lock held): a restarted
        actor takes the id over; one beside a live holder is refused."""
        held = ledger.incarnation
        if held and ledger.leaving != held and self.is_live(actor, held):
            raise ValueError(
                f"actor id '{actor}' is held by another live process (incarnation "
                f"{held}); this batch comes from incarnation {incarnation}: "
                "two processes run under one --id, give each its own"
            )
        # A new process under this id (restarted actor): its numbering restarts,
        # and the old process's waiting steps bootstrap from where it stopped.
        self._flush_window(ledger)
        ledger.incarnation, ledger.next_seq = incarnation, 0

    def _flush_window(self, ledger: ActorLedger) -> None:
        if ledger.window is not None and ledger.window.pending:
            self.replay.add_batch(*ledger.window.flush(self.obs_dim))

    def flush(self) -> int:
        """Insert every step still waiting for its n-step return (the learner is
        stopping); returns how many."""
        with self._lock:
            before = self.replay.inserted
            for ledger in self.stats.actors.values():
                self._flush_window(ledger)
            return self.replay.inserted - before

    def take_episodes(self) -> list[dict]:
        with self._lock:
            out, self.episodes = self.episodes, []
        return out

    def snapshot(self) -> dict:
        with self._lock:
            return {
                "rejected": self.stats.rejected,
                "last_rejection": self.stats.last_rejection,
                "actors": {
                    a: {
                        "received": l.received,
                        "batches": l.batches,
                        "duplicates": l.duplicates,
                        "gaps": l.gaps,
                        "lost": l.lost,
                        "early": l.early,
                        "refused": l.refused,
                        "policy_version": l.last_version,
                        "max_lag": l.max_lag,
                    }
                    for a, l in self.stats.actors.items()
                },
            }

    def restore(self, snapshot: dict, logged: bool = False) -> None:
        """Resume: keep expecting the actors' sequence numbers where they were,
        with the steps that waited in their n-step windows. ``logged``: a
        write-ahead log brings back what came after the snapshot."""
        with self._lock:
            for a, d in snapshot.get("actors", {}).items():
                ledger = self.stats.actors[a]
                ledger.received, ledger.batches = d["received"], d["batches"]
                ledger.next_seq = d.get("next_seq", d["batches"])
                ledger.incarnation = d.get("incarnation", "")
                ledger.gaps, ledger.lost = d.get("gaps", 0), d.get("lost", 0)
                ledger.duplicates = d.get("duplicates", 0)
                ledger.early, ledger.refused = d.get("early", 0), d.get("refused", 0)
                ledger.ordinal = d.get("ordinal", -1)
                ledger.unlogged_resume = not logged
                if d.get("window"):
                    ledger.window = NStepWindow(self.n_step, self.gamma)
                    ledger.window.restore(d["window"])
            self.episodes = list(snapshot.get("episodes_pending", [])) + self.episodes


def ledger_state(ingest: Ingest, also=lambda: None) -> tuple[dict, object]:
    """Snapshot plus the next expected sequence numbers (for checkpoints), and
    ``also()`` (the replay's flush and cursor) taken while no batch is being
    inserted, so that ledger and replay describe the same moment."""
    snap = ingest.snapshot()
    with ingest._lock:
        for a, l in ingest.stats.actors.items():
            snap["actors"][a].update(
                received=l.received,
                batches=l.batches,
                next_seq=l.next_seq,
                incarnation=l.incarnation,
                ordinal=l.ordinal,
                window=l.window.state() if l.window is not None else [],
            )
        # Episode summaries that came in but are not in the metrics yet: the
        # checkpoint covers their batches, so the log will not bring them back.
        snap["episodes_pending"] = list(ingest.episodes)
        extra = also()
    return snap, extra
