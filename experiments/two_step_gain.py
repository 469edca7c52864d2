"""Does looking two frontiers ahead on the known map shorten info-gain?

Info-gain scores a candidate by its own utility, g_i exp(-lambda p_i). The
two-step score adds the best follow-up: the most any other candidate j
would add after i, gamma g_j exp(-lambda (p_i + rho s_ij)). Here s_ij is
the straight distance between the goals, rho a detour factor, and gamma
discounts what i's scan may already show of j. It needs no world model, only
the candidates. Validation flats, known poses, path to 95 %, paired against
info-gain:

    python experiments/two_step_gain.py --first 100 --flats 48 --variants 0.3,1.3 0.6,1.3 1.0,1.3
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episodes import drive, paired_geomean  # noqa: E402
from rollout_teacher import HoldingChooser  # noqa: E402

from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.explorer import make_chooser  # noqa: E402
from curiosity_mapper.actors.planners import make_planner, planner_config  # noqa: E402
from curiosity_mapper.wiring import make_env  # noqa: E402

MARK = 0.95


class TwoStep:
    """log(own utility + the best discounted follow-up's)."""

    def __init__(self, decay: float, gamma: float, rho: float) -> None:
        self.decay, self.gamma, self.rho = decay, gamma, rho

    def __call__(self, phi, goals):
        gain, path = np.exp(phi[:, 0]), phi[:, 1]
        own = gain * np.exp(-self.decay * path)
        if len(own) < 2:
            return np.log(own + 1e-12)
        straight = np.hypot(*(goals[:, None, :] - goals[None, :, :]).transpose(2, 0, 1))
        follow = (
            self.gamma * gain[None, :] * np.exp(-self.decay * (path[:, None] + self.rho * straight))
        )
        np.fill_diagonal(follow, 0.0)
        return np.log(own + follow.max(axis=1) + 1e-12)


def run(job) -> float:
    variant, world = job
    env = make_env(EnvConfig(world=world, pose_source="truth", completeness_goal=MARK))
    if variant is None:
        policy = make_planner("info-gain", env)
    else:
        decay = planner_config("info-gain").decay
        policy = make_chooser(env, TwoStep(decay, *variant), safety_keep=0.0)
        policy.__class__ = HoldingChooser  # hands the scorer the candidates' goals
    info, to_mark = drive(env, policy, mark=MARK)
    env.close()
    return to_mark if to_mark is not None else float(info["trajectory_length"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--first", type=int, default=100, help="the first validation seed")
    p.add_argument("--flats", type=int, default=48)
    p.add_argument("--variants", nargs="+", default=["0.3,1.3", "0.6,1.3"], help="gamma,rho")
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    worlds = [f"flat:{args.first + i}" for i in range(args.flats)]
    variants = [None] + [tuple(float(x) for x in v.split(",")) for v in args.variants]
    out = {}
    with ProcessPoolExecutor(args.jobs) as pool:
        paths = {v: np.array(list(pool.map(run, [(v, w) for w in worlds]))) for v in variants}
    for v in variants[1:]:
        out[f"gamma {v[0]}, rho {v[1]}"] = {
            "total_m": round(float(paths[v].sum()), 1),
            **paired_geomean(paths[v], paths[None]),
        }
    print(json.dumps({"info_gain_total_m": round(float(paths[None].sum()), 1), **out}))


if __name__ == "__main__":
    main()
