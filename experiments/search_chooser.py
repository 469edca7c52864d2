"""Is there a better frontier choice than information gain per metre, within
reach of a score over the chooser's candidate features?

A cross-entropy search over :class:`~curiosity_mapper.actors.explorer.chooser.LinearScorer`'s
weights, started at info-gain's frozen rule (weight 1 on ``log_gain``, held
fixed: the argmax does not change with the scale; ``-decay`` on ``path_m``).
Each generation draws ``--population`` weight vectors and runs every one on
the same ``--flats`` training flats (new ones every generation, known poses,
start 0, a 0.95 goal); the objective is the total path to 95 %, a run that
crashed or never got there charged its length plus ``PENALTY_M``. The
elite's mean and spread are the next generation's. At the end the mean
weights and info-gain are run on ``flat:validation:N`` (selection only; no
test world is touched).

    python experiments/search_chooser.py --generations 8 --population 12 --flats 12 \
        --out results/explorer/search_chooser.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episodes import drive  # noqa: E402

from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.explorer import (  # noqa: E402
    FEATURES,
    LinearScorer,
    info_gain_weights,
    make_chooser,  # noqa: E402
)
from curiosity_mapper.actors.planners import make_planner, planner_config  # noqa: E402
from curiosity_mapper.wiring import make_env  # noqa: E402

MARK = 0.95
PENALTY_M = 20.0
# the initial spread per weight: metres-valued features get a smaller one
SIGMA0 = {
    "log_gain": 0.0,
    "path_m": 0.05,
    "log_size": 0.5,
    "extra_path_m": 0.05,
    "straightness": 0.5,
    "heading_cos": 0.3,
    "current_goal": 0.5,
    "isolation_m": 0.05,
    "advantage_m": 0.05,
    "gain_share": 1.0,
}


def run(job) -> dict:
    """One known-pose run to 95 %: ``weights`` (a list) or a planner name."""
    who, world, goal = job
    env = make_env(EnvConfig(world=world, pose_source="truth", completeness_goal=goal))
    policy = (
        make_planner(who, env) if isinstance(who, str) else make_chooser(env, LinearScorer(who))
    )
    info, to_mark = drive(env, policy, mark=MARK)
    length = float(info["trajectory_length"])
    env.close()
    ok = to_mark is not None and not info["crashed"]
    return {
        "world": world,
        "to_95_m": round(to_mark if to_mark is not None else length, 3),
        "cost_m": round(to_mark if ok else length + PENALTY_M, 3),
        "reached_95": to_mark is not None,
        "crashed": bool(info["crashed"]),
        "actions": int(info["actions"]),
        "completeness": round(float(info["completeness"]), 4),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--generations", type=int, default=8)
    p.add_argument("--population", type=int, default=12)
    p.add_argument("--elite", type=int, default=4)
    p.add_argument("--flats", type=int, default=12, help="training flats per generation")
    p.add_argument("--validation", type=int, default=32, help="flat:validation:N at the end")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("runs/search_chooser.json"))
    args = p.parse_args()
    rng = np.random.default_rng(args.seed)
    mean = info_gain_weights(planner_config("info-gain").decay)
    sigma = np.array([SIGMA0[f] for f in FEATURES])
    doc = {
        "features": list(FEATURES),
        "args": vars(args) | {"out": str(args.out)},
        "generations": [],
    }
    t0 = time.time()
    with ProcessPoolExecutor(args.jobs) as pool:
        for g in range(args.generations):
            worlds = [
                f"flat:{1000 + 1000 * (args.seed + 1) + g * args.flats + k}"
                for k in range(args.flats)
            ]
            pop = [mean.copy()] + [
                mean + sigma * rng.standard_normal(len(mean)) for _ in range(args.population - 1)
            ]
            jobs = [(list(w), world, MARK) for w in pop for world in worlds]
            rows = list(pool.map(run, jobs, chunksize=2))
            costs = [
                sum(r["cost_m"] for r in rows[i * len(worlds) : (i + 1) * len(worlds)])
                for i in range(len(pop))
            ]
            order = np.argsort(costs)
            elite = np.array([pop[i] for i in order[: args.elite]])
            entry = {
                "generation": g,
                "worlds": worlds,
                "mean_cost_m": costs[0],
                "best_cost_m": float(costs[order[0]]),
                "costs": [round(c, 2) for c in costs],
                "mean": mean.tolist(),
                "sigma": sigma.tolist(),
            }
            mean = elite.mean(axis=0)
            sigma = np.maximum(elite.std(axis=0), 0.2 * np.array([SIGMA0[f] for f in FEATURES]))
            doc["generations"].append(entry)
            print(
                f"[gen {g} {time.time() - t0:.0f}s] mean's cost {costs[0]:.1f} m, "
                f"best {costs[order[0]]:.1f} m; new mean {np.round(mean, 3).tolist()}",
                file=sys.stderr,
            )
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(doc, indent=1))
        vworlds = [f"flat:{100 + k}" for k in range(args.validation)]
        final = {"chooser": mean.tolist()}
        for name, who in (("chooser", list(mean)), ("info-gain", "info-gain")):
            rows = list(pool.map(run, [(who, w, MARK) for w in vworlds], chunksize=2))
            final[name + "_runs"] = rows
            final[name + "_to_95_total_m"] = round(sum(r["to_95_m"] for r in rows), 2)
            final[name + "_fails"] = sum((not r["reached_95"]) or r["crashed"] for r in rows)
        ratios = [
            a["to_95_m"] / b["to_95_m"]
            for a, b in zip(final["chooser_runs"], final["info-gain_runs"], strict=True)
        ]
        final["ratio_geomean"] = round(float(np.exp(np.mean(np.log(ratios)))), 4)
        doc["validation"] = final
        args.out.write_text(json.dumps(doc, indent=1))
        print(
            json.dumps({k: v for k, v in final.items() if not k.endswith("_runs")}),
        )


if __name__ == "__main__":
    main()
