"""``demo``: one episode with a hand-written policy, a picture and a summary."""

from __future__ import annotations

import sys
from pathlib import Path

from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig
from curiosity_mapper.actors.policies import RandomPolicy, WanderPolicy


def run_demo(cfg: EnvConfig, policy: str, seed: int, out: Path) -> dict:
    env = ApartmentExploreEnv(cfg)
    act = WanderPolicy(cfg.sim.lidar.beams, seed) if policy == "wander" else RandomPolicy(seed)
    obs, info = env.reset(seed=seed)
    episode_return, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(act(obs))
        episode_return += reward
        done = terminated or truncated
        if info["actions"] % 50 == 0:
            print(
                f"[demo] {info['actions']:4d} actions  completeness "
                f"{100 * info['completeness']:5.1f} %  {info['trajectory_length']:5.1f} m",
                file=sys.stderr,
            )
    out.mkdir(parents=True, exist_ok=True)
    picture = out / f"demo_{env.world.name}.png"
    env.save_png(picture)
    env.close()
    return {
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
