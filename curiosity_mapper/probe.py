"""``curiosity-mapper probe``: the critic's Q against the return it predicts.

One greedy episode of a training checkpoint's actor (the RBPF in the loop, in
process); at every action the critic's Q(s, mu(s)) (a checkpoint of the
twin-critic runs: the smaller, as its TD target took) and the discounted
return the episode really paid from there on. Where they part is where the
value function is wrong: it is how the env1 runs found the critic predicting
Q 7-12 over hundreds of actions of circling whose true return is 0.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from curiosity_mapper.actors.env import EnvConfig, config_for_spec
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.policy import Actor, load_policy
from curiosity_mapper.common.spec import EnvironmentSpec
from curiosity_mapper.learner.networks import Critic
from curiosity_mapper.wiring import make_env


def _nets(path: Path) -> tuple[Actor, list[Critic], dict]:
    blob = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(blob, dict) or "ddpg" not in blob:
        raise ConfigError(f"{path}: not a training checkpoint (a policy file has no critic)")
    actor, meta = load_policy(path)
    state = blob["ddpg"]
    dim, hidden, layers = meta["obs_dim"], meta["hidden"], meta["layers"]
    scale = np.asarray(meta["obs_scale"])
    critics = []
    for key in ("critic", "critic2"):
        if key in state:
            critic = Critic(dim, hidden, layers, scale)
            critic.load_state_dict(state[key])
            critics.append(critic.eval())
    return actor, critics, meta


@torch.no_grad()
def probe(
    checkpoint: str | Path,
    world: str = "env1",
    start: int = 0,
    seed: int = 0,
    gamma: float = 0.99,
    every: int = 25,
    max_actions: int = 500,
) -> dict:
    actor, critics, meta = _nets(Path(checkpoint))
    cfg = config_for_spec(
        replace(EnvConfig(), world=world, pose_source="rbpf", max_actions=max_actions),
        EnvironmentSpec.from_meta(meta),
    )
    env = make_env(cfg)
    obs, info = env.reset(seed=seed, options={"start": start})
    q, rewards, poses, done = [], [], [], False
    while not done:
        o = torch.as_tensor(obs, dtype=torch.float32)[None]
        a = actor(o)
        q.append(float(torch.min(torch.stack([c(o, a) for c in critics]))))
        poses.append(info["pose"][:2].tolist())
        obs, r, terminated, truncated, info = env.step(a[0].numpy())
        rewards.append(float(r))
        done = terminated or truncated
    env.close()
    ret, acc = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        acc = rewards[t] + gamma * acc
        ret[t] = acc
    q_arr = np.array(q)
    zero = ret < 1e-6  # the actions after which the episode paid nothing more
    return {
        "checkpoint": str(checkpoint),
        "world": world,
        "start": start,
        "actions": len(q),
        "completeness": round(float(info.get("final_completeness", info["completeness"])), 4),
        "critics": len(critics),
        "q_start": round(q[0], 3),
        "return_start": round(float(ret[0]), 3),
        "actions_with_no_return_left": int(zero.sum()),
        "q_mean_where_no_return_left": round(float(q_arr[zero].mean()), 3) if zero.any() else None,
        "q_minus_return_mean_abs": round(float(np.abs(q_arr - ret).mean()), 3),
        "steps": [
            {
                "t": t,
                "q": round(q[t], 3),
                "return": round(float(ret[t]), 3),
                "reward": round(rewards[t], 3),
                "xy": [round(v, 2) for v in poses[t]],
            }
            for t in range(0, len(q), every)
        ],
    }
