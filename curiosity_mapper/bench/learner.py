"""``bench learner`` and ``bench transport``.

learner: updates/s of the learner's own loop (rate limiter, replay sampling,
DDPG update) against a plain PyTorch DDPG loop with the same networks and
batch, measured alternately in one run, the best of R rounds each, at the
paper's batch (64) and at 256.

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
from curiosity_mapper.learner.config import DDPGConfig, ReplayConfig
from curiosity_mapper.learner.learner import Learner, LearnerConfig

OBS = 87


def _fill(learner: Learner, n: int, rng: np.random.Generator) -> None:
    obs = rng.normal(size=(n, OBS)).astype(np.float32)
    act = np.stack([rng.random(n), rng.uniform(-1, 1, n)], 1).astype(np.float32)
    learner.replay.add_batch(obs, act, rng.normal(size=n), obs, np.zeros(n))


class PlainDDPG:
    """CleanRL-style DDPG updates over numpy arrays: the baseline."""

    def __init__(self, actor, critic, arrays, batch: int, cfg, device: str) -> None:
        self.actor, self.critic = actor, critic
        self.actor_t, self.critic_t = copy.deepcopy(actor), copy.deepcopy(critic)
        self.a_opt = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr)
        self.c_opt = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr)
        self.arrays, self.batch, self.cfg, self.device = arrays, batch, cfg, device
        self.rng = np.random.default_rng(1)

    def run(self, updates: int) -> None:
        cfg, dev = self.cfg, self.device
        obs, act, rew, nxt, done = self.arrays
        actor, critic, actor_t, critic_t = self.actor, self.critic, self.actor_t, self.critic_t
        for _ in range(updates):
            i = self.rng.integers(0, len(rew), self.batch)
            o, a, r = (torch.from_numpy(x[i]).to(dev) for x in (obs, act, rew))
            n, d = (torch.from_numpy(x[i]).to(dev) for x in (nxt, done))
            with torch.no_grad():
                target = r + cfg.gamma * (1 - d) * critic_t(n, actor_t(n))
            loss = F.mse_loss(critic(o, a), target)
            self.c_opt.zero_grad()
            loss.backward()
            self.c_opt.step()
            a_loss = -critic(o, actor(o)).mean()
            self.a_opt.zero_grad()
            a_loss.backward()
            self.a_opt.step()
            with torch.no_grad():
                for net, tgt in ((actor, actor_t), (critic, critic_t)):
                    for p, tp in zip(net.parameters(), tgt.parameters(), strict=True):
                        tp.lerp_(p, cfg.tau)


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def _two_loops(batch: int, threads: int, device: str) -> tuple[Learner, PlainDDPG]:
    """The learner over a filled replay, and the plain loop over the same contents
    with copies of the same networks."""
    rng = np.random.default_rng(0)
    out = Path(tempfile.mkdtemp(prefix="bench-learner-"))
    cfg = LearnerConfig(
        out=str(out),
        tensorboard=False,
        torch_threads=threads,
        device=device,
        ddpg=DDPGConfig(batch_size=batch),
        replay=ReplayConfig(capacity=100_000, min_size=1000, samples_per_insert=0.0, persist=False),
    )
    learner = Learner(cfg, EnvironmentSpec(80))
    _fill(learner, 50_000, rng)
    d = cfg.ddpg
    r = learner.replay
    n = r.size
    arrays = (r.obs[:n], r.action[:n], r.reward[:n], r.next_obs[:n], r.terminated[:n])
    plain = PlainDDPG(
        copy.deepcopy(learner.ddpg.actor),
        copy.deepcopy(learner.ddpg.critic),
        arrays,
        batch,
        d,
        learner.device,
    )
    return learner, plain


def _compare(batch: int, updates: int, rounds: int, threads: int, device: str, log) -> dict:
    """Both loops, alternately, ``rounds`` times over the same replay contents."""
    learner, plain = _two_loops(batch, threads, device)

    def ours(n: int) -> None:
        for _ in range(n):
            learner.try_update()

    def timed(run, n: int) -> float:
        _sync(learner.device)
        t0 = time.perf_counter()
        run(n)
        _sync(learner.device)
        return time.perf_counter() - t0

    ours(20)  # warm both paths up
    plain.run(20)
    # Each round interleaves the two loops in short blocks, so that both see
    # the same moments of a shared, noisy machine.
    block = max(1, min(25, updates))
    rates = []
    for k in range(rounds):
        t_ours = t_plain = 0.0
        for _ in range(max(1, updates // block)):
            t_ours += timed(ours, block)
            t_plain += timed(plain.run, block)
        n = max(1, updates // block) * block
        rates.append((n / t_ours, n / t_plain))
        log(
            f"[bench learner] batch {batch} round {k + 1}: "
            f"ours {rates[-1][0]:.1f}/s, plain {rates[-1][1]:.1f}/s"
        )
    ours_r, plain_r = [r[0] for r in rates], [r[1] for r in rates]
    learner.close()
    return {
        "batch_size": batch,
        "updates_per_s": round(max(ours_r), 1),
        "baseline_updates_per_s": round(max(plain_r), 1),
        "ratio": round(max(ours_r) / max(plain_r), 3),
        "median_ratio": round(float(np.median(ours_r)) / float(np.median(plain_r)), 3),
        "rounds": [[round(a, 1), round(b, 1)] for a, b in rates],
    }


def bench_learner(
    updates: int = 300,
    rounds: int = 3,
    threads: int = 1,
    log=print,
    batches: tuple[int, ...] = (64, 256),
    device: str = "cpu",
) -> dict:
    """The learner's loop (rate limiter, replay sampling, DDPG update) against
    the plain loop, best round of ``rounds`` each, for every batch size; the
    top-level figures are the first batch size's (the paper's 64). Batches
    larger than the first run ``updates x first / batch`` updates a round."""
    torch.set_num_threads(threads)
    by_batch = [
        _compare(b, max(20, updates * batches[0] // b), rounds, threads, device, log)
        for b in batches
    ]
    head = by_batch[0]
    return {
        "updates_per_s": head["updates_per_s"],
        "baseline_updates_per_s": head["baseline_updates_per_s"],
        "ratio": head["ratio"],
        "median_ratio": head["median_ratio"],
        "batch_size": head["batch_size"],
        "by_batch": by_batch,
        "hidden": DDPGConfig().hidden,
        "torch_threads": threads,
        "device": device,
    }


def _receiving_learner(
    endpoint: str, ns: str, out: Path, capacity: int, durable: bool
) -> subprocess.Popen:
    """A learner process that only receives: it never reaches its replay's
    minimum; ``durable``: with its write-ahead log (acks after fdatasync)."""
    return subprocess.Popen(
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
            str(capacity),
            "--replay.durable" if durable else "--no-replay.durable",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _wait_until_alive(session, ns: str, timeout: float = 120.0) -> None:
    from curiosity_mapper.common import keys

    deadline = time.monotonic() + timeout
    while not list(session.liveliness().get(keys.alive_pattern(ns, "learner"), timeout=1.0)):
        if time.monotonic() > deadline:
            raise RunFailed("bench transport: the learner did not come up")
        time.sleep(0.2)


def bench_transport(
    transitions: int = 200_000, batch_size: int = 256, log=print, durable: bool = False
) -> dict:
    """Transitions/s from one sender to a receiving learner without its
    write-ahead log; ``durable``: also with it (``durable_transitions_per_s``),
    measured in the same run, one learner after the other."""
    result = _transport_round(transitions, batch_size, False, log)
    if durable:
        logged = _transport_round(transitions, batch_size, True, log)
        result["durable_transitions_per_s"] = logged["transitions_per_s"]
        result["durable_lost"] = logged["lost"]
        result["durable_log_syncs"] = logged["log_syncs"]
        result["durable_ratio"] = round(
            logged["transitions_per_s"] / max(result["transitions_per_s"], 1e-9), 3
        )
    result.pop("log_syncs")
    return result


def _transport_round(transitions: int, batch_size: int, durable: bool, log) -> dict:
    from curiosity_mapper.actors.sender import TransitionSender
    from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session

    port = free_tcp_port()
    endpoint, ns = f"tcp/127.0.0.1:{port}", f"bench{port}"
    out = Path(tempfile.mkdtemp(prefix="bench-transport-"))
    proc = _receiving_learner(endpoint, ns, out, min(transitions, 1_000_000), durable)
    try:
        with open_session(ZenohOptions(connect=[endpoint], namespace=ns)) as session:
            _wait_until_alive(session, ns)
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
        kind = "durable (write-ahead log)" if durable else "plain"
        log(f"[bench transport] {kind}: {transitions} transitions in {elapsed:.2f} s")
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
        "log_syncs": summary.get("log_syncs", 0),
    }
