"""``bench train``: the whole system's throughput, and where its time goes.

For every configuration (N actors; the RBPF service in the loop, or known
poses) a real ``train --local`` runs a fixed step budget in a scratch
folder. While it runs, a sampler reads every role's CPU time from
``/proc/PID/stat`` and the learner's status (transitions received, updates,
the rate limiter's waits) twice a second. The figures are taken over the
steady window: from the learner's first update (the replay past its minimum
size, every process up and compiled) to the moment the first actor finishes
its share (after that fewer actors run).

The same run measures each component alone on one core: the RBPF on a
recorded route, the learner's update loop, one actor's env step with the
policy network's inference. Each capacity is in env steps/s: the SLAM
service does one filter step per env step (of any actor); the learner does
``samples_per_insert / batch`` updates per env step; N actors step N envs.
``bottleneck_ratio`` is the system's env steps/s over the smallest of them.
On a machine with fewer cores than roles the components also share the
cores, so the run reports ``core_bound_steps_per_s`` too: the cores over
the CPU seconds every role spent per env step, the throughput at which the
machine itself is full.
"""

from __future__ import annotations

import os
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from curiosity_mapper.common.errors import RunFailed

TICKS = os.sysconf("SC_CLK_TCK")
LEAD = 256  # the learner's backpressure band, transitions
QUEUED = 8  # each actor's unacknowledged batches before its env loop waits


def cpu_seconds(pid: int) -> float | None:
    """utime + stime of a live process, seconds (None once it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            stat = fh.read()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2 :].split()  # the name may hold spaces
    return (int(fields[11]) + int(fields[12])) / TICKS


@dataclass
class Sample:
    t: float
    received: int
    updates: int
    limiter_wait_s: float
    ack_hold_s: float
    cpu: dict[str, float]


@dataclass
class Sampler:
    """Samples the launcher's roles until ``stop`` or an actor is within
    ``margin`` transitions of its ``quota`` (its last ones are a flush,
    which the rate limiter does not pace)."""

    launcher: object
    quota: int
    margin: int
    period: float = 0.5
    samples: list[Sample] = field(default_factory=list)
    stop: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        procs = self.launcher.procs
        while not self.stop.wait(self.period):
            actors = [p for n, p in procs.items() if n.startswith("actor")]
            st = self.launcher.status
            got = [a.get("received", 0) for a in st.get("actors", {}).values()]
            if any(p.poll() is not None for p in actors) or (
                got and max(got) >= self.quota - self.margin
            ):
                return  # the window ends with the first actor's share
            cpu = {n: cpu_seconds(p.pid) for n, p in procs.items()}
            if st.get("updates", 0) <= 0 or None in cpu.values():
                continue
            self.samples.append(
                Sample(
                    time.monotonic(),
                    int(sum(a.get("received", 0) for a in st.get("actors", {}).values())),
                    int(st["updates"]),
                    float(st.get("limiter_wait_s", 0.0)),
                    float(st.get("ack_hold_s", 0.0)),
                    cpu,
                )
            )


def steady(samples: list[Sample]) -> list[Sample]:
    """The samples from the first moment the rate limiter holds one side:
    the learner waiting for data (the actors' side is slower) or acks held
    back (the learner is). Before it the backpressure band is still filling
    and the actors run at their own pace."""
    for i in range(1, len(samples)):
        a, b = samples[i - 1], samples[i]
        if b.limiter_wait_s > a.limiter_wait_s or b.ack_hold_s > a.ack_hold_s:
            return samples[i - 1 :]
    return []


def run_configuration(
    actors: int, pose_source: str, steps: int, min_size: int, log, seed: int = 0
) -> dict:
    """One ``train --local`` run under the sampler; the window's figures."""
    from curiosity_mapper.launch import Launcher
    from curiosity_mapper.run_config import resolve

    out = Path(tempfile.mkdtemp(prefix=f"bench-train-{actors}-{pose_source}-"))
    launcher = Launcher(resolve(None, bench_sets(actors, pose_source, steps, min_size, seed, out)))
    sampler = Sampler(launcher, quota=steps // actors, margin=(QUEUED + 2) * 64)
    thread = threading.Thread(target=sampler.run, daemon=True)
    t0 = time.monotonic()
    try:
        launcher.start()
        thread.start()
        reason = launcher.wait()
    finally:
        sampler.stop.set()
        launcher.shutdown()
    thread.join(timeout=5)
    summary = launcher.summary()
    failed = {n: c for n, c in summary["exit_codes"].items() if c not in (0, None)}
    if failed or not reason.startswith("every actor"):
        raise RunFailed(f"bench train: the run stopped: {reason}, exit codes {failed} ({out})")
    s = steady(sampler.samples)
    if len(s) < 4:
        raise RunFailed(
            f"bench train: {len(s)} samples in the steady window; give more --steps ({out})"
        )
    result = {
        "actors": actors,
        "pose_source": pose_source,
        **window_figures(s[0], s[-1]),
        "wall_s": round(time.monotonic() - t0, 1),
        "env_steps": summary["env_steps"],
        "transitions_received": summary["transitions_received"],
    }
    log(
        f"[bench train] {actors} actor(s), {pose_source}: {result['env_steps_per_s']} env steps/s, "
        f"{result['updates_per_s']} updates/s over {result['window_s']:.0f} s; "
        f"CPU s {result['cpu_s']}"
    )
    return result


def bench_sets(
    actors: int, pose_source: str, steps: int, min_size: int, seed: int, out: Path
) -> list[str]:
    """The run's settings, as ``--set`` takes them."""
    sets = [f"actor.max_queued={QUEUED}"] + (["actor.slam=truth"] if pose_source == "truth" else [])
    sets += [f"run.actors={actors}", f"run.steps={steps}", f"run.out={out}", f"run.seed={seed}"]
    # A short backpressure band (LEAD transitions, not 1000; QUEUED batches,
    # not 32), so that the steady state, in which the slowest role sets the
    # pace, starts within the budget.
    return sets + [
        "run.quiet=true",
        "learner.tensorboard=false",
        f"learner.replay.min_size={min_size}",
        f"learner.replay.max_insert_lead={LEAD}",
    ]


def window_figures(a: Sample, b: Sample) -> dict:
    """Rates and CPU between two samples of the steady window."""
    dt = b.t - a.t
    steps_w = b.received - a.received
    cpu = {n: round(b.cpu[n] - a.cpu[n], 2) for n in b.cpu}
    return {
        "window_s": round(dt, 1),
        "window_env_steps": steps_w,
        "env_steps_per_s": round(steps_w / dt, 1),
        "updates_per_s": round((b.updates - a.updates) / dt, 1),
        "cpu_s": cpu,
        "cpu_ms_per_env_step": {n: round(1000 * c / max(steps_w, 1), 2) for n, c in cpu.items()},
        "limiter_wait_s": {
            "learner_waited_for_data": round(b.limiter_wait_s - a.limiter_wait_s, 1),
            "acks_held_back": round(b.ack_hold_s - a.ack_hold_s, 1),
        },
    }


def slam_capacity(log) -> float:
    """Env steps/s of the RBPF alone on one core (the service's defaults):
    the route's env steps over the filter's time on them."""
    import numba

    from curiosity_mapper.bench.slam import record_route, run_filter
    from curiosity_mapper.common.catalog import resolve_world
    from curiosity_mapper.common.sim import SimConfig
    from curiosity_mapper.slam_service.rbpf import RbpfConfig

    world = resolve_world("env1")
    route = record_route(world, SimConfig(), 0, max_steps=300)
    cfg = RbpfConfig()
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        run_filter(world, route, cfg)  # compile outside the timing
        best = 0.0
        for _ in range(2):
            t0 = time.perf_counter()
            run_filter(world, route, cfg)
            best = max(best, len(route.truth) / (time.perf_counter() - t0))
    finally:
        numba.set_num_threads(threads)
    log(f"[bench train] SLAM alone: {best:.1f} env steps/s ({cfg.particles} particles, 1 core)")
    return best


def learner_capacity(log, updates: int = 150) -> tuple[float, float]:
    """(updates/s, env steps/s) of the learner's loop alone on one thread."""
    import torch

    from curiosity_mapper.bench.learner import _fill
    from curiosity_mapper.common.spec import EnvironmentSpec
    from curiosity_mapper.learner.config import ReplayConfig
    from curiosity_mapper.learner.learner import Learner, LearnerConfig

    torch.set_num_threads(1)
    cfg = LearnerConfig(
        out=tempfile.mkdtemp(prefix="bench-train-learner-"),
        tensorboard=False,
        replay=ReplayConfig(capacity=20_000, min_size=1000, samples_per_insert=0.0, persist=False),
    )
    learner = Learner(cfg, EnvironmentSpec(80))
    _fill(learner, 10_000, np.random.default_rng(0))
    for _ in range(10):
        learner.try_update()
    best = 0.0
    for _ in range(2):
        t0 = time.perf_counter()
        for _ in range(updates):
            learner.try_update()
        best = max(best, updates / (time.perf_counter() - t0))
    learner.close()
    per_step = ReplayConfig().samples_per_insert / cfg.ddpg.batch_size  # updates per env step
    log(f"[bench train] learner alone: {best:.1f} updates/s = {best / per_step:.1f} env steps/s")
    return best, best / per_step


def beside_busy_cores(measure, log):
    """``measure()`` again while a pure-Python spin runs on each other core:
    what a component gets when its neighbours are busy. (On this project's
    2-vCPU machine the learner alone made 34-44 updates/s and 26-27 beside
    one spinning process: the vCPUs share a physical core's units.)"""
    import subprocess
    import sys

    others = max(len(os.sched_getaffinity(0)) - 1, 0)
    spins = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(others)]
    try:
        time.sleep(0.5)
        return measure()
    finally:
        for p in spins:
            p.kill()
            p.wait()


def actor_capacity(log, steps: int = 600) -> float:
    """Env steps/s of one actor alone (known poses, the env's map, the
    policy network's inference and exploration noise), one core."""
    import torch

    import curiosity_mapper.actors  # noqa: F401  (registers the env)
    from curiosity_mapper.actors.env import ApartmentExploreEnv
    from curiosity_mapper.common.policy import Actor, greedy_action
    from curiosity_mapper.common.spec import EnvironmentSpec

    torch.set_num_threads(1)
    env = ApartmentExploreEnv(world="env1")
    spec = EnvironmentSpec(80)
    net = Actor(spec.obs_dim, 512, 3, spec.scale())
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    best = 0.0
    for k in range(3):  # the first round compiles and warms up
        t0 = time.perf_counter()
        for _ in range(steps):
            a = greedy_action(net, obs) + rng.normal(0, 0.1, 2)
            obs, _, term, trunc, _ = env.step(np.clip(a, [0, -1], [1, 1]).astype(np.float32))
            if term or trunc:
                obs, _ = env.reset()
        if k:
            best = max(best, steps / (time.perf_counter() - t0))
    env.close()
    log(f"[bench train] one actor alone: {best:.1f} env steps/s")
    return best


def bench_train(
    actors: tuple[int, ...] = (1, 2, 4),
    poses: tuple[str, ...] = ("rbpf", "truth"),
    steps_per_actor: int = 1600,
    min_size: int = 300,
    log=print,
    on_result=None,
) -> list[dict]:
    """One result per (actors, pose source); each with the capacities measured
    in this run and the bottleneck and core-bound ratios. A run of N actors
    takes N x ``steps_per_actor`` env steps."""
    _, learner_steps = learner_capacity(log)
    actor_steps = actor_capacity(log)
    slam_steps = slam_capacity(log) if "rbpf" in poses else None
    quiet = lambda _m: None  # noqa: E731
    shared_learner = beside_busy_cores(lambda: learner_capacity(quiet)[1], log)
    shared_slam = beside_busy_cores(lambda: slam_capacity(quiet), log) if slam_steps else None
    log(
        f"[bench train] beside busy cores: learner {shared_learner:.1f}"
        + (f", SLAM {shared_slam:.1f}" if shared_slam else "")
        + " env steps/s"
    )
    cores = len(os.sched_getaffinity(0))
    results = []
    for pose in poses:
        for n in actors:
            r = run_configuration(n, pose, n * steps_per_actor, min_size, log)
            capacity = {"learner": round(learner_steps, 1), "actors": round(n * actor_steps, 1)}
            if pose == "rbpf":
                capacity["slam"] = round(slam_steps, 1)
            shared = {"learner": round(shared_learner, 1), "actors": capacity["actors"]}
            if pose == "rbpf":
                shared["slam"] = round(shared_slam, 1)
            slowest = min(capacity, key=capacity.get)
            per_step = sum(r["cpu_ms_per_env_step"].values()) / 1000
            core_bound = cores / per_step if per_step > 0 else float("inf")
            r.update(
                {
                    "capacity": capacity,
                    "slowest_component": slowest,
                    "bottleneck_ratio": round(r["env_steps_per_s"] / capacity[slowest], 3),
                    # The same with each component measured beside busy cores,
                    # as it runs in a system that fills them.
                    "capacity_shared": shared,
                    "bottleneck_ratio_shared": round(
                        r["env_steps_per_s"] / min(shared.values()), 3
                    ),
                    "cores": cores,
                    "core_bound_steps_per_s": round(core_bound, 1),
                    "bound_ratio": round(
                        r["env_steps_per_s"] / min(capacity[slowest], core_bound), 3
                    ),
                }
            )
            results.append(r)
            if on_result is not None:
                on_result(r)
    return results
