"""``bench learner`` and ``bench transport``.

learner: updates/s of the learner's own loop (rate limiter, replay sampling,
DDPG update) against a plain PyTorch DDPG loop with the same networks and
batch, measured alternately in one run.

transport: an actor-side TransitionSender pushing transitions through Zenoh on
loopback into a real learner process (with updates held off, so only
ingestion runs), until every batch is acknowledged; the learner's own count
tells what arrived.
"""

from __future__ import annotations

import copy
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from curiosity_mapper.common.errors import RunFailed
from curiosity_mapper.common.spec import EnvironmentSpec
from curiosity_mapper.learner.config import ReplayConfig
from curiosity_mapper.learner.learner import Learner, LearnerConfig

OBS = 87


def _fill(learner: Learner, n: int, rng: np.random.Generator) -> None:
    obs = rng.normal(size=(n, OBS)).astype(np.float32)
    act = np.stack([rng.random(n), rng.uniform(-1, 1, n)], 1).astype(np.float32)
    learner.replay.add_batch(obs, act, rng.normal(size=n), obs, np.zeros(n))


def plain_ddpg_loop(actor, critic, obs, act, rew, nxt, done, updates, batch, cfg) -> float:
    """CleanRL-style DDPG updates over numpy arrays; returns updates/s."""
    actor_t, critic_t = copy.deepcopy(actor), copy.deepcopy(critic)
    a_opt = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr)
    c_opt = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr)
    rng = np.random.default_rng(1)
    t0 = time.perf_counter()
    for _ in range(updates):
        i = rng.integers(0, len(rew), batch)
        o, a, r = torch.from_numpy(obs[i]), torch.from_numpy(act[i]), torch.from_numpy(rew[i])
        n, d = torch.from_numpy(nxt[i]), torch.from_numpy(done[i])
        with torch.no_grad():
            target = r + cfg.gamma * (1 - d) * critic_t(n, actor_t(n))
        loss = F.mse_loss(critic(o, a), target)
        c_opt.zero_grad()
        loss.backward()
        c_opt.step()
        a_loss = -critic(o, actor(o)).mean()
        a_opt.zero_grad()
        a_loss.backward()
        a_opt.step()
        with torch.no_grad():
            for net, tgt in ((actor, actor_t), (critic, critic_t)):
                for p, tp in zip(net.parameters(), tgt.parameters(), strict=True):
                    tp.lerp_(p, cfg.tau)
    return updates / (time.perf_counter() - t0)


def bench_learner(updates: int = 500, rounds: int = 3, threads: int = 1, log=print) -> dict:
    torch.set_num_threads(threads)
    rng = np.random.default_rng(0)
    out = Path(tempfile.mkdtemp(prefix="bench-learner-"))
    cfg = LearnerConfig(
        out=str(out),
        tensorboard=False,
        torch_threads=threads,
        replay=ReplayConfig(capacity=100_000, min_size=1000, samples_per_insert=0.0),
    )
    learner = Learner(cfg, EnvironmentSpec(80))
    _fill(learner, 50_000, rng)
    d = cfg.ddpg
    r = learner.replay
    n = r.size
    arrays = (r.obs[:n], r.action[:n], r.reward[:n], r.next_obs[:n], r.terminated[:n])
    plain_actor = copy.deepcopy(learner.ddpg.actor)
    plain_critic = copy.deepcopy(learner.ddpg.critic)
    for _ in range(20):  # warm both paths up
        learner.try_update()
    plain_ddpg_loop(plain_actor, plain_critic, *arrays, 20, d.batch_size, d)
    ours, plain = [], []
    for k in range(rounds):
        t0 = time.perf_counter()
        for _ in range(updates):
            learner.try_update()
        ours.append(updates / (time.perf_counter() - t0))
        plain.append(plain_ddpg_loop(plain_actor, plain_critic, *arrays, updates, d.batch_size, d))
        log(f"[bench learner] round {k + 1}: ours {ours[-1]:.1f}/s, plain {plain[-1]:.1f}/s")
    learner.close()
    o, p = float(np.median(ours)), float(np.median(plain))
    return {
        "updates_per_s": round(o, 1),
        "baseline_updates_per_s": round(p, 1),
        "ratio": round(o / p, 3),
        "batch_size": d.batch_size,
        "hidden": d.hidden,
        "torch_threads": threads,
        "device": learner.device,
    }


def bench_transport(transitions: int = 200_000, batch_size: int = 256, log=print) -> dict:
    from curiosity_mapper.actors.sender import TransitionSender
    from curiosity_mapper.common import keys
    from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session

    port = free_tcp_port()
    endpoint, ns = f"tcp/127.0.0.1:{port}", f"bench{port}"
    out = Path(tempfile.mkdtemp(prefix="bench-transport-"))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "curiosity_mapper",
            "learner",
            "--listen",
            endpoint,
            "--namespace",
            ns,
            "--out",
            str(out),
            "--no-tensorboard",
            "--replay.min-size",
            str(10**9),
            "--replay.capacity",
            str(min(transitions, 1_000_000)),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        with open_session(ZenohOptions(connect=[endpoint], namespace=ns)) as session:
            deadline = time.monotonic() + 120
            while not list(
                session.liveliness().get(keys.alive(ns, "learner", "learner"), timeout=1.0)
            ):
                if time.monotonic() > deadline:
                    raise RunFailed("bench transport: the learner did not come up")
                time.sleep(0.2)
            sender = TransitionSender(
                session,
                ns,
                "bench",
                OBS,
                batch_size=batch_size,
                max_queued=64,
                window=16,
                spec=EnvironmentSpec(80).to_dict(),
            )
            rng = np.random.default_rng(0)
            obs = rng.normal(size=(1024, OBS)).astype(np.float32)
            act = np.zeros(2, np.float32)
            t0 = time.perf_counter()
            for i in range(transitions):
                o = obs[i % 1024]
                sender.add(o, act, 0.1, o, False, policy_version=0)
            sender.drain(timeout=300)
            elapsed = time.perf_counter() - t0
            sender.close()
        log(f"[bench transport] {transitions} transitions in {elapsed:.2f} s")
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=120)
    summary = json.loads((out / "summary.json").read_text())
    received = int(summary["per_actor_transitions"].get("bench", 0))
    return {
        "transitions_per_s": round(transitions / elapsed, 1),
        "sent": transitions,
        "received": received,
        "lost": transitions - received,
        "duplicates_dropped": summary["duplicates"],
        "resends": sender.stats.resends,
        "batch_size": batch_size,
        "bytes_per_transition": 4 * (2 * OBS + 4),
    }
