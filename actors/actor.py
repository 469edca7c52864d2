"""``curiosity-mapper actor``: one simulated apartment streaming experience.

The env (with the remote SLAM service as its pose source, or the in-process
RBPF / ground truth when asked), the chosen reward, a local copy of the policy
with exploration noise (OU on the actions, or adaptive noise on the weights).
Transitions (s, a, r, s', terminated, episode end; truncation ends an episode
but is not terminal) go to the learner in acknowledged batches; episode
summaries ride with them and are also published for the monitor. New weights
are swapped in between steps. SIGINT/SIGTERM end the episode loop and flush
what was collected before the process exits.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from actors.env import ApartmentExploreEnv, EnvConfig, observation_size
from actors.guide import GuideConfig, frontier_guide
from actors.noise import NoiseConfig, make_exploration
from actors.sender import TransitionSender
from actors.weights import LocalPolicy, WeightReceiver
from common import keys
from common.codec import encode
from common.config import param
from common.process import run_role
from common.transport import ZenohOptions, open_session

log = logging.getLogger("actor")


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
    max_queued: int = param(256, "batches kept while unacknowledged (then the actor waits)")
    ack_timeout: float = param(
        30.0,
        "seconds before an unacknowledged batch is sent again (the learner may hold "
        "acks back up to its max_ack_delay)",
    )
    weights_timeout: float = param(120.0, "seconds to wait for the learner's first weights")
    status_every: float = param(2.0, "seconds between status messages")
    torch_threads: int = param(1, "threads for the local policy")
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    guide: GuideConfig = field(default_factory=GuideConfig)
    env: EnvConfig = field(default_factory=EnvConfig)


def _pose_source(cfg: ActorConfig, session, ns: str):
    if cfg.slam == "remote":
        from actors.slam_client import RemoteSlamPoseSource

        return RemoteSlamPoseSource(session, ns, cfg.actor_id, cfg.slam_service or None,
                                    discover_timeout=120.0)  # fmt: skip
    return cfg.slam  # "rbpf" / "truth": built by the env


def run(cfg: ActorConfig, zopts: ZenohOptions, stop: threading.Event | None = None) -> dict:
    stop = stop or threading.Event()
    torch.set_num_threads(max(1, cfg.torch_threads))
    ns = zopts.namespace
    beams = cfg.env.sim.lidar.beams
    with open_session(zopts) as session:
        import zenoh

        token = session.liveliness().declare_token(keys.alive(ns, "actor", cfg.actor_id))
        status_pub = session.declare_publisher(
            keys.actor_status(ns, cfg.actor_id), congestion_control=zenoh.CongestionControl.DROP
        )
        episode_pub = session.declare_publisher(
            keys.actor_episode(ns, cfg.actor_id), congestion_control=zenoh.CongestionControl.DROP
        )
        receiver = WeightReceiver(session, ns)
        policy = LocalPolicy()
        log.info("actor %s up (pid %d, namespace %s); waiting for weights", cfg.actor_id,
                 os.getpid(), ns)  # fmt: skip
        if not receiver.fetch(policy, cfg.weights_timeout):
            raise RuntimeError(f"actor {cfg.actor_id}: no weights from a learner within "
                               f"{cfg.weights_timeout:.0f} s")  # fmt: skip
        obs_dim = observation_size(beams, cfg.env.novelty_sectors)
        takes = policy.actor.obs_scale.shape[0]
        if takes != obs_dim:
            raise RuntimeError(
                f"actor {cfg.actor_id}: the learner's policy takes {takes} observation values,"
                f" this actor's env gives {obs_dim} (--novelty-sectors "
                f"{cfg.env.novelty_sectors}): start both with the same --novelty-sectors"
            )
        env = ApartmentExploreEnv(cfg.env, pose_source=_pose_source(cfg, session, ns))
        slam = _slam_info(cfg, env.pose_source)
        sender = TransitionSender(
            session, ns, cfg.actor_id, obs_dim, cfg.batch_size, cfg.max_queued,
            ack_timeout=cfg.ack_timeout, give_up=stop,
        )  # fmt: skip
        rng = np.random.default_rng(cfg.seed)
        explore = make_exploration(cfg.noise, rng)
        guide = (
            frontier_guide(cfg.guide, env, np.random.default_rng([cfg.seed, 1]))
            if cfg.guide.kind != "none"
            else None
        )
        low, high = env.action_space.low, env.action_space.high
        episodes = steps = 0
        t_start = last_status = time.monotonic()
        swaps = 0
        last = {}
        try:
            while not stop.is_set():
                if cfg.max_episodes and episodes >= cfg.max_episodes:
                    break
                if cfg.max_steps and steps >= cfg.max_steps:
                    break
                obs, info = env.reset(seed=int(rng.integers(2**31)) if episodes == 0 else None)
                explore.reset(policy.actor, policy.version)
                if guide is not None:
                    guide.reset(info["completeness"], policy.version)
                ep_return, done = 0.0, False
                while not done and not stop.is_set():
                    if cfg.max_steps and steps >= cfg.max_steps:
                        break  # the step budget ends mid-episode: its steps are kept
                    if receiver.poll(policy):  # between steps, never inside one
                        swaps += 1
                        explore.weights_changed(policy.actor)
                    action = guide.act(obs) if guide is not None else None
                    if action is None:
                        action = explore.act(policy.actor, obs)
                    action = np.clip(action, low, high).astype(np.float32)
                    next_obs, reward, terminated, truncated, info = env.step(action)
                    if guide is not None:
                        guide.observe(info["completeness"])
                    done = terminated or truncated
                    sender.add(obs, action, reward, next_obs, terminated, policy.version,
                               episode_end=done)  # fmt: skip
                    obs, ep_return, steps = next_obs, ep_return + reward, steps + 1
                    now = time.monotonic()
                    if now - last_status >= cfg.status_every:
                        _status(status_pub, cfg, steps, episodes, t_start, policy, receiver,
                                sender, last, slam, explore)  # fmt: skip
                        last_status = now
                if not done:
                    break  # stopped mid-episode (signal or step budget)
                episodes += 1
                last = {
                    "actor": cfg.actor_id, "episode": episodes,
                    "completeness": float(info.get("final_completeness", info["completeness"])),
                    "actions": int(info["actions"]), "length_m": float(info["trajectory_length"]),
                    "return": float(ep_return), "crashed": bool(info["crashed"]),
                    "policy_version": policy.version, "world": str(info["world"]),
                    "start": int(info["start"]), "env_steps": steps,
                    "guided_actions": guide.actions if guide is not None else 0,
                }  # fmt: skip
                sender.add_episode(last)
                episode_pub.put(encode("episode", **last))
                log.info("episode %d: completeness %.1f %%, %d actions, %.1f m, return %.1f%s%s %s",
                         episodes, 100 * last["completeness"], last["actions"], last["length_m"],
                         last["return"], " (crash)" if last["crashed"] else "",
                         f" ({last['guided_actions']} guided)" if last["guided_actions"] else "",
                         explore.stats() or "")  # fmt: skip
        finally:
            flushed = sender.close(timeout=30.0)
            env.close()
            _status(status_pub, cfg, steps, episodes, t_start, policy, receiver, sender, last,
                    slam, explore)  # fmt: skip
            receiver.close()
            token.undeclare()
        result = {
            "actor": cfg.actor_id, "episodes": episodes, "env_steps": steps,
            "acked_transitions": sender.stats.acked_transitions, "flushed": flushed,
            "policy_version": policy.version, "weight_swaps": swaps,
        }  # fmt: skip
        log.info("actor %s stopped: %s", cfg.actor_id, result)
        return result


def _slam_info(cfg: ActorConfig, pose_source) -> dict:
    """Where this actor's map lives (the monitor asks there for snapshots)."""
    if cfg.slam != "remote":
        return {"mode": cfg.slam}
    return {"mode": "remote", "service": pose_source.client.service_id,
            "session": pose_source.session_name}  # fmt: skip


def _status(
    pub, cfg, steps, episodes, t_start, policy, receiver, sender, last, slam, explore
) -> None:
    elapsed = max(time.monotonic() - t_start, 1e-9)
    st = {
        "steps": steps,
        "steps_per_s": round(steps / elapsed, 2),
        "episodes": episodes,
        "policy_version": policy.version,
        "policy_lag": max(0, receiver.newest_seen - policy.version),
        "unacked_batches": sender.unacked,
        "acked_transitions": sender.stats.acked_transitions,
        "resends": sender.stats.resends,
        "blocked_s": round(sender.stats.blocked_s, 2),
        "weights_rejected": receiver.rejected,
        "last_episode": last,
        "slam": slam,
        "noise": {"kind": cfg.noise.kind, **explore.stats()},
    }
    pub.put(encode("status", role="actor", id=cfg.actor_id, stats=st))


def main(cfg: ActorConfig, zopts: ZenohOptions) -> None:
    """Run until SIGINT/SIGTERM."""
    run_role(lambda stop: run(cfg, zopts, stop))
