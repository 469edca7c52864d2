"""Does a policy slow down near walls? Its commanded forward speed, binned by
the nearest LiDAR reading, over evaluation episodes on validation flats
(known poses, evaluate's 99 % goal, start 0, seed 0). One markdown row per
policy: the mean v / v_max of the steps in each band, and (in brackets) the
share of the steps spent there.

    python experiments/speed_near_walls.py results/policies/curiosity_general.pt \
        run14_s1.pt --worlds flat:130,flat:131,flat:132

Run 14 (general runs): a clearance cost weighted by speed squared should show as a
lower speed in the bands below the cost's 0.45 m, not as fewer steps there.
Validation flats only: it refuses test worlds like ``validate`` does.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from curiosity_mapper.actors.env import ApartmentExploreEnv
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.evaluate import eval_config_for, make_policy, run_episode
from curiosity_mapper.validate import check_validation_only

EDGES = (0.2, 0.3, 0.4, 0.5, 0.7, np.inf)  # nearest reading, m


class _Logged:
    """A policy that notes the nearest reading and its v for every decision."""

    def __init__(self, policy, env: ApartmentExploreEnv) -> None:
        self.policy, self.env = policy, env
        self.near: list[float] = []
        self.v: list[float] = []

    @property
    def finished(self) -> bool:
        return self.policy.finished

    def reset(self) -> None:
        self.policy.reset()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action = self.policy(obs)
        self.near.append(float(self.env.sim.ranges.min()))
        self.v.append(min(max(float(action[0]), 0.0), 1.0))
        return action


def speeds(policy_file: str, worlds: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(nearest reading, commanded v / v_max) of every step the policy chose,
    in evaluate's own episodes (start 0, seed 0)."""
    check_validation_only(worlds)
    cfg, _ = eval_config_for(policy_file)
    near, v = [], []
    for world in worlds:
        env = ApartmentExploreEnv(cfg, world=world)
        logged = _Logged(make_policy(policy_file, env, 0), env)
        run_episode(env, logged, start=0, seed=0)
        env.close()
        near += logged.near
        v += logged.v
    return np.array(near), np.array(v)


def row(label: str, near: np.ndarray, v: np.ndarray) -> str:
    cells = []
    for lo, hi in zip(EDGES[:-1], EDGES[1:], strict=True):
        inside = (near >= lo) & (near < hi)
        share = 100 * inside.mean()
        cells.append(f"{v[inside].mean():.2f} ({share:.0f} %)" if inside.any() else "-")
    return f"| {label} | " + " | ".join(cells) + f" | {len(v)} |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("policies", nargs="+", help="policy files")
    ap.add_argument("--worlds", required=True, help="comma-separated validation flats")
    args = ap.parse_args()
    worlds = args.worlds.split(",")
    bands = [
        f"{lo:g}-{hi:g} m" if np.isfinite(hi) else f">= {lo:g} m"
        for lo, hi in zip(EDGES[:-1], EDGES[1:], strict=True)
    ]
    print("| policy | " + " | ".join(bands) + " | steps |")
    print("| --- " * (len(bands) + 2) + "|")
    for path in args.policies:
        try:
            near, v = speeds(path, worlds)
        except ConfigError as e:
            sys.exit(f"speed_near_walls: {e}")
        print(row(str(Path(path).with_suffix("")), near, v), flush=True)


if __name__ == "__main__":
    main()
