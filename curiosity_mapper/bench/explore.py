"""``bench explore``: what one control step of an explorer costs, on one
thread, beside the classical planner it is measured against.

A control step is one call of the policy: the map read, the planning map,
the candidates and their scores, the path follower and, for an explorer
file, its collision monitor. Each policy drives one run per world from
start 0 with the seed of evaluate's first run (RBPF or known poses, goal
0.99, the action budget), so the steps measured are the steps of a real
episode; the simulator's and the SLAM's time is not counted.
"""

from __future__ import annotations

import time

import numpy as np

from curiosity_mapper.actors.env import EnvConfig
from curiosity_mapper.common.process import use_one_thread
from curiosity_mapper.evaluate import make_policy, policy_label
from curiosity_mapper.wiring import make_env


def _one_run(spec: str, world: str, poses: str) -> dict:
    env = make_env(EnvConfig(world=world, pose_source=poses, completeness_goal=0.99))
    policy = make_policy(spec, env, 0)
    obs, info = env.reset(seed=0, options={"start": 0})
    policy.reset()
    times, done = [], False
    while not done:
        t0 = time.perf_counter()
        action = policy(obs)
        times.append(time.perf_counter() - t0)
        if policy.finished:
            break
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    env.close()
    ms = 1000.0 * np.asarray(times)
    return {
        "policy": policy_label(spec),
        "world": world,
        "steps": len(ms),
        "mean_ms": round(float(ms.mean()), 3),
        "p99_ms": round(float(np.percentile(ms, 99)), 3),
        "max_ms": round(float(ms.max()), 3),
        "completeness": round(float(env.map_completeness()), 4),
        "length_m": round(float(info["trajectory_length"]), 2),
        "crashed": bool(info["crashed"]),
    }


def bench_explore(policies: list[str], worlds: list[str], poses: str = "truth", log=None) -> dict:
    """Per-step times of every policy on every world (one thread; the first
    policy's first world is driven once first, to compile the kernels)."""
    use_one_thread()  # numba's too: an RBPF update would set torch's back to numba's
    _one_run(policies[0], worlds[0], "truth")  # numba and torch warm-up
    rows = []
    for world in worlds:
        for spec in policies:
            row = _one_run(spec, world, poses)
            rows.append(row)
            if log is not None:
                log(
                    f"[bench explore] {row['policy']} on {world}: {row['steps']} steps, "
                    f"mean {row['mean_ms']:.2f} ms, p99 {row['p99_ms']:.2f} ms"
                )
    out: dict = {"poses": poses, "runs": rows}
    for spec in policies:
        mine = [r for r in rows if r["policy"] == policy_label(spec)]
        steps = sum(r["steps"] for r in mine)
        out.setdefault("policies", {})[policy_label(spec)] = {
            "mean_ms": round(sum(r["mean_ms"] * r["steps"] for r in mine) / steps, 3),
            "worst_p99_ms": max(r["p99_ms"] for r in mine),
        }
    first, *rest = policies
    base = out["policies"][policy_label(first)]["mean_ms"]
    out["ratio"] = {  # the first policy's mean step time / each other's
        policy_label(s): round(base / out["policies"][policy_label(s)]["mean_ms"], 3) for s in rest
    }
    return out
