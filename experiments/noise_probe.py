"""Is a stall a brittle limit cycle of the deterministic policy? A policy file
on validation flats (known poses, evaluate's 99 % goal and seeds), its two
outputs with Gaussian noise of SIGMA added and clipped to the action box; one
JSON line with completeness, crashes and the runs the action limit ended.

    python experiments/noise_probe.py results/policies/curiosity_general.pt --sigma 0.1

General run 8 ran it on flat:140-169 (`results/general/run8/finalists/probe*.json`).
Validation flats only: it refuses test worlds like ``validate`` does.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from curiosity_mapper.actors.env import ApartmentExploreEnv
from curiosity_mapper.evaluate import at_limit, eval_config_for, make_policy, run_episode
from curiosity_mapper.validate import check_validation_only


class NoisyPolicy:
    """``inner``'s action plus N(0, sigma^2) on each output, clipped to the box."""

    finished = False

    def __init__(self, inner, sigma: float, rng: np.random.Generator) -> None:
        self.inner, self.sigma, self.rng = inner, sigma, rng

    def reset(self) -> None:
        self.inner.reset()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action = np.asarray(self.inner(obs), dtype=np.float32)
        action = action + self.rng.normal(0.0, self.sigma, 2).astype(np.float32)
        return np.clip(action, [0.0, -1.0], [1.0, 1.0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("policy")
    ap.add_argument("--sigma", type=float, default=0.1)
    ap.add_argument("--first", type=int, default=140, help="first validation flat seed")
    ap.add_argument("--count", type=int, default=30)
    args = ap.parse_args()
    worlds = [f"flat:{i}" for i in range(args.first, args.first + args.count)]
    check_validation_only(worlds)
    cfg, _ = eval_config_for(args.policy)
    rows = []
    for i, world in enumerate(worlds):
        env = ApartmentExploreEnv(cfg, world=world)
        policy = make_policy(args.policy, env, 0)
        if args.sigma > 0:
            policy = NoisyPolicy(policy, args.sigma, np.random.default_rng(args.first + i))
        rows.append(run_episode(env, policy, 0, 0))
        env.close()
    print(
        json.dumps(
            {
                "sigma": args.sigma,
                "policy": args.policy,
                "worlds": f"{worlds[0]}..{worlds[-1]}",
                "completeness_mean": round(float(np.mean([r["completeness"] for r in rows])), 4),
                "crashes": sum(r["crashed"] for r in rows),
                "at_limit": at_limit(rows, cfg.max_actions),
                "runs": len(rows),
            }
        )
    )


if __name__ == "__main__":
    main()
