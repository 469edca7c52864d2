"""The DDPG learner without its transport: config, networks built for an
observation spec, replay, ingest, rate limiter, checkpoints, metrics.

``learner/service.py`` puts it behind Zenoh as its own process; the serial
runner, the benches and the tests use it in-process.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch

from curiosity_mapper.common.codec import CodecError, decode, encode, error_payload, pack_weights
from curiosity_mapper.common.config import param, to_dict
from curiosity_mapper.common.errors import ConfigError, SpecMismatch
from curiosity_mapper.common.files import atomic_write_text
from curiosity_mapper.common.policy import policy_meta, save_policy
from curiosity_mapper.common.runs import code_version, run_on_record
from curiosity_mapper.common.spec import EnvironmentSpec
from curiosity_mapper.learner import wal
from curiosity_mapper.learner.checkpoint import (
    latest_checkpoint,
    load_latest,
    load_published,
    save_checkpoint,
    save_published,
)
from curiosity_mapper.learner.config import DDPGConfig, ReplayConfig
from curiosity_mapper.learner.ddpg import DDPG
from curiosity_mapper.learner.ingest import Ingest, ledger_state
from curiosity_mapper.learner.metrics import Metrics, plot_curves
from curiosity_mapper.learner.replay import RateLimiter, ReplayBuffer

log = logging.getLogger("learner")
CURVES_EVERY_S = 60.0  # curves.png is for people: a redraw a minute is plenty


@dataclass
class LearnerConfig:
    """The learner process."""

    out: str = param("runs/train", "run folder: checkpoints, metrics, curves")
    resume: bool = param(
        False,
        "continue from the newest checkpoint in --out and the write-ahead log after it "
        "(before the first checkpoint: from the log alone)",
    )
    sign_key: str = param(
        "",
        "sign every weights message with this Ed25519 private key (PEM; actors and serve "
        "check it with --verify-key; `curiosity-mapper signing-key` makes a pair)",
        metavar="PEM",
    )
    device: str = param("cpu", "torch device", choices=["cpu", "cuda", "auto"])
    seed: int = param(0, "torch and replay seed")
    beams: int = param(
        0,
        "LiDAR beams the networks take (0: adopt the first actor's observation spec, or "
        "the checkpoint's on --resume; actors with another spec are refused)",
    )
    frontier_sectors: int = param(0, "frontier sectors in the observation (with --beams)")
    frontier_field: int = param(0, "frontier field directions in the observation (with --beams)")
    map_crop: int = param(0, "map crop squares a side in the observation (with --beams)")
    map_crop_cell: float = param(0.1, "map crop square side, metres (with --beams)")
    frontier_clearance: float = param(
        0.0, "the frontier searches' clearance from walls, metres (with --beams)"
    )
    max_range: float = param(10.0, "LiDAR range of the observation (with --beams)")
    publish_every: int = param(50, "updates between published weight versions")
    checkpoint_every: int = param(1000, "updates between checkpoints")
    checkpoint_keep: int = param(3, "checkpoints kept")
    policy_every: int = param(
        0,
        "also keep an actor-only policy file OUT/policies/policy_<updates>.pt every N updates, "
        "never rotated (for a validation curve and model selection; 0: off)",
    )
    status_every: float = param(2.0, "seconds between metrics rows / status messages")
    torch_threads: int = param(1, "threads torch may use for updates")
    max_updates: int = param(0, "stop after this many updates (0: run until stopped)")
    tensorboard: bool = param(True, "write TensorBoard event files")
    ddpg: DDPGConfig = field(default_factory=DDPGConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)


def pick_device(name: str) -> str:
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("--device cuda asked for, but torch sees no CUDA device")
    return name


def _run_folder(cfg: LearnerConfig) -> Path:
    """``--out``, created; a folder that holds a run already only with --resume."""
    out = Path(cfg.out)
    there = run_on_record(out)
    if wal.has_records(out / wal.FOLDER):
        there.append(f"{wal.FOLDER}/ (acknowledged batches)")
    if not cfg.resume and there:
        raise ConfigError(
            f"--out {out} holds a run already ({', '.join(there[:3])}): "
            "pass --resume to go on with it, or choose another --out"
        )
    out.mkdir(parents=True, exist_ok=True)
    return out


def _flag_spec(cfg: LearnerConfig) -> EnvironmentSpec | None:
    """The observation spec the flags give (with --beams), else None (adopt one)."""
    if cfg.beams <= 0:
        return None
    return EnvironmentSpec(
        cfg.beams,
        max_range=cfg.max_range,
        frontier_sectors=cfg.frontier_sectors,
        frontier_field=cfg.frontier_field,
        map_crop=cfg.map_crop,
        map_crop_cell=cfg.map_crop_cell,
        frontier_clearance=cfg.frontier_clearance,
    )


class Learner:
    """Everything but the transport: usable in-process by tests and benches."""

    def __init__(
        self,
        cfg: LearnerConfig,
        spec: EnvironmentSpec | None = None,
        provenance: dict | None = None,
    ) -> None:
        self.cfg = cfg
        # How the run was made (its resolved configuration, the code's
        # version): embedded in every checkpoint and policy file.
        self.provenance = provenance or {
            "config": {"learner": to_dict(cfg)},
            "code_version": code_version(),
        }
        self.out = _run_folder(cfg)
        torch.set_num_threads(max(1, cfg.torch_threads))
        self.device = pick_device(cfg.device)
        r = cfg.replay
        self.limiter = RateLimiter(
            r.samples_per_insert, r.min_size, r.spi_tolerance, r.max_insert_lead
        )
        self.version = 0
        self.metrics = Metrics(self.out, tensorboard=cfg.tensorboard)
        self.last_checkpoint: Path | None = None
        self._curves: threading.Thread | None = None  # the redraw in flight, if any
        self._curves_at = float("-inf")
        self.last_losses: dict[str, float] = {}
        self.inserted_before = 0  # transitions received by earlier runs (resume)
        self._weights_cache: tuple[int, bytes] | None = None
        self.replay_flush_s = 0.0  # the last checkpoint's replay flush
        # The write-ahead log (acks are durable), the segments the checkpoints
        # of this process start, and what a resume brought back from where.
        self.durable = cfg.replay.durable and cfg.replay.persist
        self.wal: wal.WriteAheadLog | None = None
        self._wal_marks: list[int] = []
        self.restored: dict = {}
        # The networks exist once the observation spec is known: given, from
        # the flags, from the checkpoint, or adopted from the first actor.
        self.spec: EnvironmentSpec | None = None
        self.ddpg: DDPG | None = None
        self.replay: ReplayBuffer | None = None
        self.ingest: Ingest | None = None
        # Whether (actor id, incarnation) is a live process: the service sets
        # it from the actors' liveliness tokens (alone: unknown, never live).
        self.is_live = lambda actor, incarnation: False
        self._lock = threading.Lock()
        if spec is None:
            spec = _flag_spec(cfg)
        found, logged, info = None, [], {}
        if cfg.resume:
            spec, found, logged, info = self._on_record(spec)
        if spec is not None:
            self._build(spec)
        if found is not None:
            self._resume(*found)
        if cfg.resume:
            self._replay_log(logged, info, found)
        if self.durable:
            self._open_log(info.get("next_segment", 0))

    @property
    def ready(self) -> bool:
        """Whether the networks exist (the observation spec is known)."""
        return self.spec is not None

    # -- the write-ahead log -------------------------------------------------------------

    def _on_record(self, spec: EnvironmentSpec | None) -> tuple:
        """What --resume goes on from: (spec, newest readable checkpoint or
        None, the logged batches after it, what the log scan found)."""
        found = load_latest(self.out)
        if found is None and latest_checkpoint(self.out) is not None:
            raise ConfigError(
                f"--resume: no readable checkpoint under {self.out} (each one is damaged): "
                "what they held was acknowledged; refusing to start on less"
            )
        if found is None and not self.durable and run_on_record(self.out):
            raise ConfigError(
                f"--resume: no readable checkpoint under {self.out}, and without the "
                "write-ahead log (replay.durable off) nothing else holds what was acknowledged"
            )
        if found is not None:
            saved = EnvironmentSpec.from_meta(found[0]["meta"])
            if spec is not None:
                saved.check(spec, f"the checkpoint in {self.out}", "the given spec")
            spec = saved
        logged, info = self._read_log(found) if self.durable else ([], {})
        if spec is None and logged:
            spec = _logged_spec(logged[0])
        return spec, found, logged, info

    def _read_log(self, found) -> tuple[list, dict]:
        """The logged batches after the checkpoint (all of them without one)."""
        first = 0
        if found is not None:
            first = found[0].get("wal_segment")
            if first is None:  # a checkpoint from before the log: nothing follows it
                return [], {"next_segment": _next_free(self.out / wal.FOLDER)}
        else:
            present = wal.segments(self.out / wal.FOLDER)
            if present and present[0][0] != 0:
                raise ConfigError(
                    f"{present[0][1]}: the write-ahead log starts at segment {present[0][0]} "
                    f"but no readable checkpoint under {self.out} covers the ones before"
                )
        logged, info = wal.recover(self.out / wal.FOLDER, first)
        if found is not None and not info["segments"]:
            raise ConfigError(
                f"{wal.segment_path(self.out / wal.FOLDER, first)}: missing, and "
                f"{found[1].name} covers the write-ahead log only up to it: batches "
                "acknowledged after that checkpoint cannot be restored"
            )
        return list(logged), info

    def _replay_log(self, logged: list, info: dict, found) -> None:
        """Insert the logged batches through the ledger and say what came back."""
        from_checkpoint = 0
        if found is not None:
            actors = found[0].get("ingest", {}).get("actors", {})
            from_checkpoint = int(sum(d["received"] for d in actors.values()))
        from_log = sum(self.ingest.replay_logged(payload, str(path)) for path, payload in logged)
        per_actor = self.ingest.snapshot()["actors"] if self.ingest is not None else {}
        self.restored = {
            "per_actor": {a: d["received"] for a, d in per_actor.items()},
            "checkpoint": str(found[1]) if found is not None else None,
            "from_checkpoint": from_checkpoint,
            "from_log": int(from_log),
            "log_batches": len(logged),
            "log_segments": info.get("segments", 0),
            "torn_tail": info.get("torn", ""),
            "durable": self.durable,
        }
        log.info("restored per actor: %s", json.dumps(self.restored["per_actor"]))
        if found is None and not logged:
            log.info("--resume: nothing acknowledged on record under %s: starting empty", self.out)
            return
        log.info(
            "resumed %d acknowledged transitions: %d from %s, %d from the write-ahead log "
            "(%d batches in %d segments)%s",
            from_checkpoint + from_log, from_checkpoint,
            found[1].name if found is not None else "no checkpoint", from_log,
            len(logged), info.get("segments", 0),
            f"; a torn last record of {info['torn']} dropped (never acked)"
            if info.get("torn") else "",
        )  # fmt: skip

    def _open_log(self, segment: int) -> None:
        folder = self.out / wal.FOLDER
        if not self.cfg.resume:  # a fresh run: at most empty segments of an earlier start
            for _, path in wal.segments(folder):
                path.unlink()
        self.wal = wal.WriteAheadLog(folder, segment)
        self._wal_marks = [segment]
        if self.ingest is not None:
            self.ingest.wal = self.wal

    def _build(self, spec: EnvironmentSpec) -> None:
        cfg = self.cfg
        self.ddpg = DDPG(cfg.ddpg, spec.obs_dim, spec.scale(), self.device, cfg.seed)
        folder = self.out / "replay" if cfg.replay.persist else None
        self.replay = ReplayBuffer(
            cfg.replay.capacity, spec.obs_dim, cfg.seed, cfg.ddpg.gamma, folder, reopen=cfg.resume
        )
        self.ingest = ingest = Ingest(
            self.replay,
            spec.obs_dim,
            lambda: self.version,
            cfg.ddpg.n_step,
            cfg.ddpg.gamma,
            spec=spec,
            is_live=lambda actor, incarnation: self.is_live(actor, incarnation),
        )
        ingest.wal = self.wal  # None until the log is open (and while it is replayed)
        self.spec = spec  # last: the update loop starts once this is set

    def adopt(self, spec: EnvironmentSpec, who: str) -> None:
        """Take ``who``'s observation spec if none is known yet; otherwise
        raise :class:`SpecMismatch` unless it is the same."""
        with self._lock:
            if self.spec is None:
                self._build(spec)
                log.info("networks built for %s's observation: %s", who, spec.describe())
                return
        self.spec.check(spec, "the learner's networks", who)

    @property
    def obs_dim(self) -> int:
        return self.spec.obs_dim

    def weights_reply(self, payload: bytes) -> tuple[bool, bytes]:
        """Answer a weights query: (ok, weights) or (False, why not)."""
        try:
            msg = decode(payload, expect="weights.query") if payload else None
            if msg is not None and msg.get("obs_spec") is not None:
                self.adopt(EnvironmentSpec.from_dict(msg["obs_spec"]), "the asking actor")
        except (CodecError, SpecMismatch) as exc:
            return False, error_payload(str(exc))
        if not self.ready:
            return False, error_payload(
                "the learner has no observation spec yet: ask with "
                "yours (obs_spec), or start it with --beams"
            )
        return True, self.weights_payload()

    def parse_ingest(self, payload: bytes):
        """(message, None) or (None, error reply); a batch that names its spec
        lets a learner without one build its networks."""
        if not self.ready:
            try:
                msg = decode(payload, expect=("transitions", "leaving"))
                if msg.get("spec") is not None:
                    self.adopt(EnvironmentSpec.from_dict(msg["spec"]), f"actor {msg['actor']}")
            except (CodecError, SpecMismatch) as exc:
                return None, error_payload(str(exc))
            if not self.ready:
                return None, error_payload("the learner has no observation spec yet")
        return self.ingest.parse(payload)

    # -- state -------------------------------------------------------------------------

    def meta(self) -> dict:
        """What every file the learner writes says about itself: the network,
        the observation spec, and how the run was made."""
        return {
            **policy_meta(self.spec, self.cfg.ddpg.hidden, self.cfg.ddpg.layers),
            **self.provenance,
        }

    def checkpoint(self) -> Path:
        state = {
            "format": "curiosity-mapper/checkpoint/v1",
            "ddpg": self.ddpg.state_dict(),
            "actor": self.ddpg.actor.state_dict(),
            "meta": self.meta(),
            "counters": {
                "updates": self.ddpg.updates,
                "version": self.version,
                "samples": self.limiter.samples,
                "inserted": self.inserted_before + self.replay.inserted,
                "episodes": len(self.metrics.episodes),
            },
            "config": to_dict(self.cfg),
        }
        state["ingest"], (replay, segment) = ledger_state(self.ingest, self._covered_state)
        if replay is not None:
            state["replay"] = replay
        if segment is not None:
            state["wal_segment"] = segment  # it covers the log below this segment
        self.last_checkpoint = save_checkpoint(
            self.out, self.ddpg.updates, state, to_dict(self.cfg), self.cfg.checkpoint_keep
        )
        if segment is not None:
            # Segments go once every kept checkpoint covers them (an unreadable
            # newest one falls back to an older one, which needs its log).
            self._wal_marks.append(segment)
            keep = self.cfg.checkpoint_keep
            if len(self._wal_marks) >= keep:
                self._wal_marks = self._wal_marks[-keep:]
                self.wal.drop_before(self._wal_marks[0])
        return self.last_checkpoint

    def _covered_state(self) -> tuple[dict | None, int | None]:
        """(the replay's part, the log segment after it), taken with no batch
        being inserted: the checkpoint covers the log below that segment."""
        replay = self._replay_state()
        return replay, self.wal.rotate() if self.wal is not None else None

    def save_policy_snapshot(self) -> Path:
        """The actor alone at this update count, with its observation layout."""
        meta = {
            **self.meta(),
            "policy_version": self.version,
            "updates": self.ddpg.updates,
            "transitions": self.inserted_before + self.replay.inserted,
            "episodes": len(self.metrics.episodes),
        }
        path = self.out / "policies" / f"policy_{self.ddpg.updates:08d}.pt"
        path.parent.mkdir(parents=True, exist_ok=True)
        return save_policy(path, self.ddpg.actor, meta)

    def _replay_state(self) -> dict | None:
        """The replay's part of a checkpoint: its files flushed, its cursor."""
        if not self.replay.persistent:
            return None
        t0 = time.perf_counter()
        self.replay.flush()
        self.replay_flush_s = time.perf_counter() - t0
        return self.replay.state()

    def _resume(self, state: dict, path: Path) -> None:
        self.ddpg.load_state_dict(state["ddpg"])
        c = state["counters"]
        self.version = c["version"]
        self.inserted_before = c["inserted"]
        if self.replay.persistent and "replay" in state:
            # The same transitions as at the checkpoint (what arrived later is
            # lost, and the ledger counts it: those actors' next batches are gaps),
            # and the limiter where it was.
            self.replay.restore(state["replay"])
            self.limiter.samples = c["samples"]
            self.inserted_before = c["inserted"] - self.replay.inserted
            log.info("replay restored: %d transitions", self.replay.size)
        # Without a saved replay the buffer and the limiter start empty.
        logged = self.durable and "wal_segment" in state
        self.ingest.restore(state.get("ingest", {}), logged=logged)
        self.last_checkpoint = path
        # Episodes logged after this checkpoint (a process killed before its
        # next one) taught the networks nothing that survived: they leave
        # episodes.csv, so its rows are the episodes the run has learned from.
        lost = self.metrics.episodes.truncate(c["episodes"], self.out / "episodes.lost.csv")
        if lost:
            log.warning("%d episodes logged after %s moved to episodes.lost.csv", lost, path.name)
        # The checkpoint's weights are none that went out under a number
        # (versions are cut after checkpoints, and any published after this
        # one are lost with the kill): they take the next unused number.
        published = load_published(self.out)
        if published > self.version:
            log.warning(
                "policy versions %d..%d went out after %s; their weights are lost",
                self.version + 1, published, path.name,
            )  # fmt: skip
        self.version = max(self.version, published) + 1
        save_published(self.out, self.version)
        log.info("resumed from %s: %d updates, policy version %d", path, c["updates"], self.version)

    def weights_payload(self) -> bytes:
        if self._weights_cache is None or self._weights_cache[0] != self.version:
            flat, spec = pack_weights(self.ddpg.actor_weights())
            payload = encode(
                "weights",
                version=self.version,
                updates=self.ddpg.updates,
                flat=flat,
                spec=spec,
                obs_spec=self.spec.to_dict(),
            )
            self._weights_cache = (self.version, payload)
        return self._weights_cache[1]

    # -- the update loop -----------------------------------------------------------------

    def try_update(self, wait: float = 0.05) -> bool:
        """One DDPG update if the rate limiter allows within ``wait`` seconds."""
        b = self.cfg.ddpg.batch_size
        if not self.ready:
            time.sleep(wait)
            return False
        if not self.limiter.wait(lambda: self.replay.inserted, b, wait):
            return False
        batch = self.replay.sample(b, self.device)
        self.limiter.sampled(b)
        self.last_losses.update(self.ddpg.update(batch))  # delayed actor steps: keep its last
        return True

    def train_step(self, wait: float = 0.05) -> bool:
        """One update if allowed, then the cadence that follows it: a new
        weights version every ``publish_every`` updates, a checkpoint (and
        curves) every ``checkpoint_every``. True when a new version is out."""
        return self.try_update(wait) and self.after_update()

    def after_update(self) -> bool:
        """The cadence after an update: checkpoint and curves, then a new
        weights version; True when a new version is out."""
        u = self.ddpg.updates
        if u % self.cfg.checkpoint_every == 0:
            self.checkpoint()
            self.write_curves()
        if self.cfg.policy_every and u % self.cfg.policy_every == 0:
            self.save_policy_snapshot()
        if u % self.cfg.publish_every == 0:
            self.version += 1
            save_published(self.out, self.version)
            return True
        return False

    def done(self) -> bool:
        return bool(
            self.cfg.max_updates and self.ready and self.ddpg.updates >= self.cfg.max_updates
        )

    def record_episodes(self) -> int:
        if not self.ready:
            return 0
        eps = self.ingest.take_episodes()
        for e in eps:
            self.metrics.episode(self.ddpg.updates, e)
        return len(eps)

    def status(self, updates_per_s: float) -> dict:
        if not self.ready:
            return {
                "updates": 0,
                "updates_per_s": 0.0,
                "policy_version": self.version,
                "waiting_for": "an actor's observation spec",
                "replay_size": 0,
                "replay_capacity": self.cfg.replay.capacity,
                "inserted": 0,
                "samples_per_insert": 0.0,
                "limiter_wait_s": 0.0,
                "ack_hold_s": 0.0,
                "episodes": 0,
                "rejected": 0,
                "last_rejection": "",
                "actors": {},
                "losses": {},
                "device": self.device,
            }
        snap = self.ingest.snapshot()
        return {
            "updates": self.ddpg.updates,
            "updates_per_s": round(updates_per_s, 2),
            "policy_version": self.version,
            "replay_size": self.replay.size,
            "replay_capacity": self.replay.capacity,
            "inserted": self.inserted_before + self.replay.inserted,
            "samples_per_insert": round(self.limiter.samples / max(self.replay.inserted, 1), 2),
            "limiter_wait_s": round(self.limiter.waited_s, 1),
            "ack_hold_s": round(self.limiter.insert_waited_s, 1),
            "episodes": len(self.metrics.episodes),
            "rejected": snap["rejected"],
            "last_rejection": snap["last_rejection"],
            "actors": snap["actors"],
            "restored": self.restored,
            "losses": self.last_losses,
            "device": self.device,
        }

    def summary(self) -> dict:
        snap = self.ingest.snapshot() if self.ready else {"actors": {}, "rejected": 0}
        per_actor = {a: d["received"] for a, d in snap["actors"].items()}
        return {
            "episodes": len(self.metrics.episodes),
            "env_steps": int(sum(per_actor.values())),
            "transitions_received": int(sum(per_actor.values())),
            "per_actor_transitions": per_actor,
            "per_actor_policy_version": {a: d["policy_version"] for a, d in snap["actors"].items()},
            "max_policy_lag": max((d["max_lag"] for d in snap["actors"].values()), default=0),
            "learner_updates": self.ddpg.updates if self.ready else 0,
            "policy_version": self.version,
            "checkpoint": str(self.last_checkpoint) if self.last_checkpoint else None,
            "observation_spec": self.spec.to_dict() if self.ready else None,
            "rejected": snap["rejected"],
            "gaps": int(sum(d["gaps"] for d in snap["actors"].values())),
            "lost_by_learner": int(sum(d["lost"] for d in snap["actors"].values())),
            "restored": self.restored,
            "durable": self.durable,
            "log_syncs": self.wal.syncs if self.wal is not None else 0,
            "duplicates": int(sum(d["duplicates"] for d in snap["actors"].values())),
            "guided_episodes": sum(
                1 for r in self.metrics.episodes.rows if r.get("guided_actions", 0)
            ),
        }

    def finish(self) -> dict:
        """The end of a run: pending n-step steps in, a last checkpoint and
        curves, ``summary.json``; returns the summary."""
        if self.ready:
            self.ingest.flush()  # steps still waiting for their n-step return
            self.record_episodes()
            self.checkpoint()
            self.write_curves(wait=True)
        summary = self.summary()
        atomic_write_text(self.out / "summary.json", json.dumps(summary, indent=2))
        return summary

    def write_curves(self, wait: bool = False) -> None:
        """Redraw ``curves.png``. A redraw costs 0.8 s (2.4 s the first time,
        matplotlib's import): drawn in the training loop it held back updates,
        weights and the status messages (a monitor window of 2 s saw none).
        So it is drawn on a thread, one at a time, at most once per
        ``CURVES_EVERY_S``; ``wait``: now, here, after any in flight (the end)."""
        if not self.metrics.episodes.rows:
            return
        busy = self._curves is not None and self._curves.is_alive()
        if not wait and (busy or time.monotonic() - self._curves_at < CURVES_EVERY_S):
            return  # the cadence's usual case: nothing copied, nothing drawn
        rows = list(self.metrics.episodes.rows)  # the thread draws what was logged now
        path, title = self.out / "curves.png", f"{len(rows)} episodes"
        if wait:
            if busy:
                self._curves.join()
            plot_curves(rows, path, title)
            return
        self._curves_at = time.monotonic()

        def draw() -> None:
            try:
                plot_curves(rows, path, title)
            except Exception as exc:  # a picture must never end a run
                log.warning("curves.png not drawn: %s", exc)

        self._curves = threading.Thread(target=draw, name="curves", daemon=True)
        self._curves.start()

    def close(self) -> None:
        self.metrics.close()
        if self.wal is not None:
            self.wal.close()


def _logged_spec(record) -> EnvironmentSpec:
    """The observation spec the first logged batch names (resume without a
    checkpoint and without --beams)."""
    path, payload = record
    try:
        spec = decode(payload, expect="transitions").get("spec")
    except CodecError as exc:
        raise ConfigError(f"{path}: the first logged batch does not decode: {exc}") from exc
    if spec is None:
        raise ConfigError(f"{path}: the logged batches name no observation spec: pass --beams")
    return EnvironmentSpec.from_dict(spec)


def _next_free(folder: Path) -> int:
    present = wal.segments(folder)
    return present[-1][0] + 1 if present else 0
