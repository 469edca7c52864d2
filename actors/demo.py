"""``demo``: one episode with a hand-written policy, a picture and a summary."""

from __future__ import annotations

import sys
from pathlib import Path

from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig
from curiosity_mapper.actors.policies import RandomPolicy, WanderPolicy
from curiosity_mapper.actors.recording import EpisodeRecorder


def run_demo(cfg: EnvConfig, policy: str, seed: int, out: Path, record: Path | None = None) -> dict:
    """``record``: also write the episode to this MCAP file."""
    recorder = EpisodeRecorder(path=record) if record is not None else None
    env = ApartmentExploreEnv(cfg)
    act = WanderPolicy(cfg.sim.lidar.beams, seed) if policy == "wander" else RandomPolicy(seed)
    obs, info = env.reset(seed=seed)
    if recorder is not None:
        recorder.start(env)
    episode_return, done = 0.0, False
    while not done:
        action = act(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        episode_return += reward
        done = terminated or truncated
        if recorder is not None:
            recorder.step(env, action, reward, info)
        if info["actions"] % 50 == 0:
            print(
                f"[demo] {info['actions']:4d} actions  completeness "
                f"{100 * info['completeness']:5.1f} %  {info['trajectory_length']:5.1f} m",
                file=sys.stderr,
            )
    if recorder is not None:
        recorder.finish(env)
    out.mkdir(parents=True, exist_ok=True)
    picture = out / f"demo_{env.world.name}.png"
    env.save_png(picture)
    env.close()
    recorded = {"recording": str(record)} if recorder is not None and not recorder.failed else {}
    return {
        **recorded,
        "world": env.world.name,
        "policy": policy,
        "reward": cfg.reward,
        "actions": info["actions"],
        "completeness": round(float(info["completeness"]), 4),
        "length_m": round(float(info["trajectory_length"]), 3),
        "crashed": bool(info["crashed"]),
        "return": round(episode_return, 3),
        "picture": str(picture),
    }
