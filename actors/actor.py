"""``curiosity-mapper actor``: one simulated apartment streaming experience.

:class:`ActorLoop` is the episode loop over the four interfaces it is handed
(the env's :class:`PoseSource`, the :class:`LocalPolicy`, a
:class:`TransitionSink` and a :class:`WeightSource`) plus a telemetry sink: it
knows nothing of Zenoh, so ``train --serial`` and the tests run it in one
process. :func:`run` wires it over Zenoh for the actor process; the pose
source (remote SLAM service, in-process RBPF, ground truth) is built by the
application and handed in.

The env with its reward and a local copy of the policy with exploration noise
(OU on the actions, or adaptive noise on the weights).
Transitions (s, a, r, s', terminated, episode end; truncation ends an episode
but is not terminal) go to the learner in acknowledged batches; episode
summaries ride with them and are also published for the monitor. New weights
are swapped in between steps. SIGINT/SIGTERM end the episode loop and flush
what was collected before the process exits.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig, environment_spec
from curiosity_mapper.actors.guide import GuideConfig, frontier_guide
from curiosity_mapper.actors.noise import NoiseConfig, make_exploration
from curiosity_mapper.actors.recording import EpisodeRecorder
from curiosity_mapper.actors.sender import TransitionSender
from curiosity_mapper.actors.weights import WeightReceiver
from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import encode
from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import RunFailed, SpecMismatch
from curiosity_mapper.common.files import atomic_write_text
from curiosity_mapper.common.interfaces import PoseSource, TransitionSink, WeightSource
from curiosity_mapper.common.policy import LocalPolicy
from curiosity_mapper.common.presence import claim
from curiosity_mapper.common.process import serve_role
from curiosity_mapper.common.signing import WeightsVerifier
from curiosity_mapper.common.transport import ZenohOptions, access_hint, open_session

log = logging.getLogger("actor")
# After SIGINT/SIGTERM the flush gets this long in all, learner or not: a stop
# asked for must come within 5 s, also when the learner is gone.
STOP_FLUSH_S = 2.0
WAIT_STATUS_S = 0.5  # the shortest wait between statuses while the first weights are awaited


@dataclass
class ActorConfig:
    """One actor process."""

    actor_id: str = param("actor0", "this actor's id (unique in the run)")
    slam: str = param("remote", "pose source", choices=["remote", "rbpf", "truth"])
    slam_service: str = param("", "SLAM service id to use (empty: pick among the live ones)")
    seed: int = param(0, "env, noise and SLAM seed")
    max_episodes: int = param(0, "stop after this many episodes (0: until stopped)")
    max_steps: int = param(0, "stop after this many env steps (0: until stopped)")
    batch_size: int = param(64, "transitions per message to the learner")
    max_queued: int = param(
        32,
        "batches kept while unacknowledged, then the env loop waits: the learner's held acks "
        "pace the actor once this fills (256 let a known-pose actor run 16k steps ahead)",
    )
    ack_timeout: float = param(
        30.0,
        "seconds before an unacknowledged batch is sent again (the learner may hold "
        "acks back up to its max_ack_delay)",
    )
    weights_timeout: float = param(120.0, "seconds to wait for the learner's first weights")
    verify_key: str = param(
        "",
        "load only weights signed by the learner's key (its Ed25519 public key, PEM)",
        metavar="PEM",
    )
    status_every: float = param(2.0, "seconds between status messages")
    state_every: int = param(
        5, "env steps between live-state messages (poses, scan) for monitor --foxglove; 0: none"
    )
    torch_threads: int = param(1, "threads for the local policy")
    report: str = param("", "write the final report (JSON: episodes, env_steps, ...) here on exit")
    record: str = param(
        "", "write every episode as an MCAP file into this folder (Foxglove)", metavar="DIR"
    )
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    guide: GuideConfig = field(default_factory=GuideConfig)
    env: EnvConfig = field(default_factory=EnvConfig)


class Telemetry:
    """Where the loop's status and episode summaries go (may drop; the
    learner gets the summaries with the transitions anyway). Silent here."""

    def status(self, stats: dict) -> None:
        pass

    def episode(self, summary: dict) -> None:
        pass

    def state(self, fields: dict) -> None:
        pass


class ZenohTelemetry(Telemetry):
    def __init__(self, session, ns: str, actor_id: str) -> None:
        import zenoh

        drop = zenoh.CongestionControl.DROP
        self.actor_id = actor_id
        self.status_pub = session.declare_publisher(
            keys.actor_status(ns, actor_id), congestion_control=drop
        )
        self.episode_pub = session.declare_publisher(
            keys.actor_episode(ns, actor_id), congestion_control=drop
        )
        self.state_pub = session.declare_publisher(
            keys.actor_state(ns, actor_id), congestion_control=drop
        )

    def status(self, stats: dict) -> None:
        self.status_pub.put(encode("status", role="actor", id=self.actor_id, stats=stats))

    def episode(self, summary: dict) -> None:
        self.episode_pub.put(encode("episode", **summary))

    def state(self, fields: dict) -> None:
        self.state_pub.put(encode("state", actor=self.actor_id, **fields))


class ActorLoop:
    """Episodes until the budget (``max_episodes`` / ``max_steps``) or ``stop``.

    :meth:`start` loads the first weights; each :meth:`step` is one env step
    (a reset first when an episode ended); :meth:`close` flushes the sink and
    returns the actor's final report. :meth:`run` does all three."""

    def __init__(
        self,
        cfg: ActorConfig,
        env: ApartmentExploreEnv,
        policy: LocalPolicy,
        sink: TransitionSink,
        weights: WeightSource,
        telemetry: Telemetry | None = None,
        stop: threading.Event | None = None,
        slam_info: dict | None = None,
    ) -> None:
        self.cfg, self.env, self.policy, self.sink, self.weights = cfg, env, policy, sink, weights
        self.telemetry = telemetry or Telemetry()
        self.stop = stop or threading.Event()
        self.slam_info = slam_info or {"mode": cfg.slam}
        self.recorder = EpisodeRecorder(cfg.record, label=cfg.actor_id) if cfg.record else None
        self.rng = np.random.default_rng(cfg.seed)
        self.explore = make_exploration(cfg.noise, self.rng)
        self.guide = (
            frontier_guide(cfg.guide, env, np.random.default_rng([cfg.seed, 1]))
            if cfg.guide.kind != "none"
            else None
        )
        self.low, self.high = env.action_space.low, env.action_space.high
        self.episodes = self.steps = self.swaps = 0
        self.last: dict = {}
        self.obs = None
        self.info: dict = {}
        self.ep_return = 0.0
        self.t_start = self.last_status = time.monotonic()
        self.phase = "acting"  # "waiting": for the learner's first weights

    def start(self) -> None:
        """Load the learner's current weights (or raise: none came, or they do
        not take this env's observation)."""
        cfg = self.cfg
        # The learner's first weights can take a minute (its warm-up); the
        # status goes on meanwhile, so that a monitor sees a live actor waiting.
        # (status_every 0, a status every step, waits in WAIT_STATUS_S slices)
        every = max(cfg.status_every, WAIT_STATUS_S)
        deadline = time.monotonic() + cfg.weights_timeout
        fetched = False
        self.phase = "waiting"
        try:
            while not fetched and not self.stop.is_set():
                self.telemetry.status(self.status())
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                fetched = self.weights.fetch(self.policy, min(every, left), self.stop)
        finally:
            self.phase = "acting"
        if not fetched:
            if self.stop.is_set():
                return  # asked to stop while waiting: no step runs, nothing failed
            raise RunFailed(
                f"actor {cfg.actor_id}: no weights from a learner within "
                f"{cfg.weights_timeout:.0f} s"
            )
        spec = self.env.environment_spec
        if self.policy.obs_dim != spec.obs_dim:
            raise SpecMismatch(
                f"actor {cfg.actor_id}: the learner's policy takes {self.policy.obs_dim} "
                f"observation values, this actor's env gives {spec.describe()}: start both "
                "with the same observation options (--sim.lidar.beams, --frontier-sectors, "
                "--frontier-field, --map-crop)"
            )

    def _budget_left(self) -> bool:
        cfg = self.cfg
        if self.stop.is_set() or (cfg.max_steps and self.steps >= cfg.max_steps):
            return False
        return not (self.obs is None and cfg.max_episodes and self.episodes >= cfg.max_episodes)

    def step(self) -> bool:
        """One env step; False when the budget is spent or a stop was asked for
        (a step budget may end an episode midway: its steps are kept)."""
        if not self._budget_left():
            return False
        if self.obs is None:
            seed = int(self.rng.integers(2**31)) if self.episodes == 0 else None
            self.obs, self.info = self.env.reset(seed=seed)
            if self.recorder is not None:
                self.recorder.start(self.env)
            self.explore.reset(self.policy.actor, self.policy.version)
            if self.guide is not None:
                self.guide.reset(self.info["completeness"], self.policy.version)
            self.ep_return = 0.0
        if self.weights.poll(self.policy):  # between steps, never inside one
            self.swaps += 1
            self.explore.weights_changed(self.policy.actor)
        action = self.guide.act(self.obs) if self.guide is not None else None
        if action is None:
            action = self.explore.act(self.policy.actor, self.obs)
        action = np.clip(action, self.low, self.high).astype(np.float32)
        next_obs, reward, terminated, truncated, self.info = self.env.step(action)
        if self.guide is not None:
            self.guide.observe(self.info["completeness"])
        done = terminated or truncated
        if self.cfg.state_every and self.steps % self.cfg.state_every == 0:
            self.telemetry.state(
                {
                    "actions": int(self.info["actions"]),
                    "episode": self.episodes + 1,
                    "world": str(self.info["world"]),
                    "pose_estimate": self.info["pose_estimate"],
                    "pose": self.info["pose"],
                    "ranges": self.env.sim.ranges,
                    "completeness": float(self.info["completeness"]),
                }
            )
        if self.recorder is not None:
            self.recorder.step(self.env, action, reward, self.info)
            if done:
                self.recorder.finish(self.env)
        self.sink.add(
            self.obs, action, reward, next_obs, terminated, self.policy.version, episode_end=done
        )
        self.obs, self.ep_return, self.steps = next_obs, self.ep_return + reward, self.steps + 1
        if done:
            self._episode_ended()
        now = time.monotonic()
        if now - self.last_status >= self.cfg.status_every:
            self.telemetry.status(self.status())
            self.last_status = now
        return True

    def _episode_ended(self) -> None:
        info, guide = self.info, self.guide
        self.episodes += 1
        self.obs = None
        self.last = {
            "actor": self.cfg.actor_id,
            "episode": self.episodes,
            "completeness": float(info.get("final_completeness", info["completeness"])),
            "actions": int(info["actions"]),
            "length_m": float(info["trajectory_length"]),
            "return": float(self.ep_return),
            "crashed": bool(info["crashed"]),
            "policy_version": self.policy.version,
            "world": str(info["world"]),
            "start": int(info["start"]),
            "env_steps": self.steps,
            "guided_actions": guide.actions if guide is not None else 0,
        }
        self.sink.add_episode(self.last)
        self.telemetry.episode(self.last)
        last = self.last
        log.info(
            "episode %d: completeness %.1f %%, %d actions, %.1f m, return %.1f%s%s %s",
            self.episodes,
            100 * last["completeness"],
            last["actions"],
            last["length_m"],
            last["return"],
            " (crash)" if last["crashed"] else "",
            f" ({last['guided_actions']} guided)" if last["guided_actions"] else "",
            self.explore.stats() or "",
        )

    def status(self) -> dict:
        elapsed = max(time.monotonic() - self.t_start, 1e-9)
        stats = self.sink.stats
        return {
            "phase": self.phase,
            "steps": self.steps,
            "steps_per_s": round(self.steps / elapsed, 2),
            "episodes": self.episodes,
            "policy_version": self.policy.version,
            "policy_lag": max(0, self.weights.newest_seen - self.policy.version),
            "unacked_batches": self.sink.unacked,
            "acked_transitions": stats.acked_transitions,
            "resends": stats.resends,
            "blocked_s": round(stats.blocked_s, 2),
            "weights_rejected": self.weights.rejected,
            "last_episode": self.last,
            "slam": self.slam_info,
            "noise": {"kind": self.cfg.noise.kind, **self.explore.stats()},
        }

    def close(self, flush_timeout: float = 30.0) -> dict:
        """Flush the sink, close the env, send the last status: the final report.
        A stop asked for (a signal) flushes for at most ``STOP_FLUSH_S``; a spent
        budget waits as long as acks keep coming."""
        stopped = self.stop.is_set()
        flushed = self.sink.close(timeout=flush_timeout, limit=STOP_FLUSH_S if stopped else None)
        unacked = self.sink.unacked_transitions
        if self.recorder is not None:  # an episode cut by the budget: its file as far as it got
            self.recorder.close()
        self.env.close()
        self.telemetry.status(self.status())
        result = {
            "actor": self.cfg.actor_id,
            "episodes": self.episodes,
            "env_steps": self.steps,
            "acked_transitions": self.sink.stats.acked_transitions,
            "flushed": flushed,
            # env steps the learner never acknowledged: dropped with this process
            "unacked_transitions": unacked,
            "unacked_fate": "dropped" if unacked else "none",
            "policy_version": self.policy.version,
            "weight_swaps": self.swaps,
        }
        log.info("actor %s stopped: %s", self.cfg.actor_id, result)
        return result

    def run(self) -> dict:
        try:
            self.start()
            while self.step():
                pass
        finally:
            result = self.close()
        return result


PoseSourceFactory = Callable[[object, str, ActorConfig], "PoseSource | Callable | None"]


def run(
    cfg: ActorConfig,
    zopts: ZenohOptions,
    make_pose_source: PoseSourceFactory,
    stop: threading.Event | None = None,
) -> dict:
    """The actor process over Zenoh: ``make_pose_source(session, ns, cfg)`` is
    the application's choice of pose source for ``cfg.slam``."""
    stop = stop or threading.Event()
    torch.set_num_threads(max(1, cfg.torch_threads))
    ns = zopts.namespace
    spec = environment_spec(cfg.env)
    with open_session(zopts, stop=stop) as session:
        token, incarnation = claim(session, ns, "actor", cfg.actor_id)
        telemetry = ZenohTelemetry(session, ns, cfg.actor_id)
        verifier = WeightsVerifier(cfg.verify_key) if cfg.verify_key else None
        receiver = WeightReceiver(session, ns, spec, verifier)
        log.info(
            "actor %s up (pid %d, namespace %s); waiting for weights", cfg.actor_id, os.getpid(), ns
        )
        try:
            env = ApartmentExploreEnv(cfg.env, pose_source=make_pose_source(session, ns, cfg))
            sender = TransitionSender(
                session,
                ns,
                cfg.actor_id,
                spec.obs_dim,
                cfg.batch_size,
                cfg.max_queued,
                ack_timeout=cfg.ack_timeout,
                give_up=stop,
                spec=spec.to_dict(),
                incarnation=incarnation,
            )
            loop = ActorLoop(
                cfg,
                env,
                LocalPolicy(),
                sender,
                receiver,
                telemetry,
                stop,
                _slam_info(cfg, env.pose_source),
            )
            try:
                result = loop.run()
            except RunFailed as exc:
                raise RunFailed(str(exc) + access_hint(zopts, _weights_flows(ns))) from exc
            if cfg.report:
                atomic_write_text(cfg.report, json.dumps(result))
            return result
        finally:
            receiver.close()
            token.undeclare()


def _weights_flows(ns: str) -> list[tuple[str, str]]:
    return [
        ("query", keys.learner_weights_query(ns)),
        ("declare_subscriber", keys.learner_weights(ns)),
    ]


def _slam_info(cfg: ActorConfig, pose_source) -> dict:
    """Where this actor's map lives (the monitor asks there for snapshots)."""
    if cfg.slam != "remote":
        return {"mode": cfg.slam}
    return {
        "mode": "remote",
        "service": pose_source.client.service_id,
        "session": pose_source.session_name,
    }


def main(cfg: ActorConfig, zopts: ZenohOptions, make_pose_source: PoseSourceFactory) -> None:
    """Run until SIGINT/SIGTERM."""
    serve_role(lambda stop: run(cfg, zopts, make_pose_source, stop))
