"""Tune each classical planner on validation flats and freeze the choice.

A small grid over each planner's key parameters, every point run on the same
validation flats (known poses, start 0, evaluate's seed, the 500-action
budget, the 0.99 goal). One run gives both figures the choice is made on:
the path to 95 % (the metres driven when the map the goal is judged on first
reached 0.95: what a run under a 0.95 goal drives, counted at its full length
when it never got there) and the final completeness under the 0.99 goal.
The choice per planner: the smallest total path to 95 % among the points with
no crash, a mean completeness >= 97 % and every run reaching 95 %. A run
again merges into ``--out``: the planners not named keep their points.

    python experiments/tune_planners.py --flats 16 --out results/planners/tuning.json --freeze

Writes the sweep (every run and a summary per point) to ``--out`` and, with
``--freeze``, each planner's choice to ``configs/planners/<name>.toml``.
Validation seeds (100-199) only.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from curiosity_mapper.actors.env import EnvConfig
from curiosity_mapper.actors.planners import FROZEN_DIR, make_planner, planner_names
from curiosity_mapper.common.catalog import split_of
from curiosity_mapper.common.config import to_toml
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.wiring import make_env

GOAL, MARK = 0.99, 0.95
# Each planner's grid: the parameters its rule hinges on, its defaults included.
# The first sweep chose at a grid's edge for every planner (info-gain's decay
# 0.1 of 0.1-1.0, nearest's and distance-advantage's replan 2 of 2-5, ...):
# each grid now reaches past that choice, and a choice at an edge is reported.
GRIDS: dict[str, dict[str, list]] = {
    "nearest": {"min_frontier_size": [0.25, 0.5, 1.0, 2.0], "replan_every": [1, 2, 5]},
    "explore-lite": {
        "potential_scale": [3.0, 10.0, 30.0, 100.0],
        "min_frontier_size": [0.5, 1.0, 2.0],
    },
    # candidates 6 against 12 moved its path by 1-2 % (first sweep): 12 stays
    "distance-advantage": {"radius": [1.5, 3.0, 6.0], "replan_every": [1, 2, 5]},
    "info-gain": {"decay": [0.025, 0.05, 0.1, 0.25], "replan_every": [1, 2, 5]},
    "tsp": {"max_nodes": [3, 6, 12], "min_frontier_size": [0.25, 0.5, 1.0]},
}


def at_edge(name: str, params: dict) -> list[str]:
    """The parameters of a chosen point that lie at an end of their grid
    (replanning at every action is as often as it gets: not an edge)."""
    grid = GRIDS[name]
    ends = {k: {grid[k][0], grid[k][-1]} - ({1} if k == "replan_every" else set()) for k in params}
    return [k for k, v in params.items() if len(grid[k]) > 1 and v in ends[k]]


def points(name: str) -> list[dict]:
    grid = GRIDS[name]
    return [dict(zip(grid, values, strict=True)) for values in itertools.product(*grid.values())]


def run(job: tuple[str, dict, str]) -> dict:
    """One known-pose run of planner ``name`` with ``overrides`` on ``world``."""
    name, overrides, world = job
    env = make_env(EnvConfig(world=world, pose_source="truth", completeness_goal=GOAL))
    planner = make_planner(name, env, **overrides)
    obs, info = env.reset(seed=0, options={"start": 0})
    planner.reset()
    to_mark, think, done = None, 0.0, False
    while not done:
        t0 = time.perf_counter()
        action = planner(obs)
        think += time.perf_counter() - t0
        if planner.finished:
            break
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        if to_mark is None and info["completeness"] >= MARK:
            to_mark = float(info["trajectory_length"])
    length = float(info["trajectory_length"])
    completeness = info.get("final_completeness", env.map_completeness())
    env.close()
    return {
        "planner": name,
        "params": overrides,
        "world": world,
        "completeness": round(float(completeness), 4),
        "length_m": round(length, 3),
        "to_95_m": round(to_mark if to_mark is not None else length, 3),
        "reached_95": to_mark is not None,
        "actions": int(info["actions"]),
        "crashed": bool(info["crashed"]),
        "decision_ms": round(1000 * think / max(planner.steps, 1), 3),
    }


def summarise(rows: list[dict]) -> dict:
    n = len(rows)
    return {
        "runs": n,
        "to_95_total_m": round(sum(r["to_95_m"] for r in rows), 2),
        "reached_95": sum(r["reached_95"] for r in rows),
        "completeness_mean": round(sum(r["completeness"] for r in rows) / n, 4),
        "crashes": sum(r["crashed"] for r in rows),
        "decision_ms_mean": round(sum(r["decision_ms"] for r in rows) / n, 2),
    }


def choose(summaries: list[dict]) -> dict:
    """The shortest total path to 95 % among the safe, complete points: no
    crash, mean completeness >= 97 %, and every run reached 95 % (a run that
    gave up early would count at its short full length); else the fewest
    crashes, then the highest completeness."""
    ok = [
        s
        for s in summaries
        if s["crashes"] == 0 and s["completeness_mean"] >= 0.97 and s["reached_95"] == s["runs"]
    ]
    if ok:
        return min(ok, key=lambda s: s["to_95_total_m"])
    return min(summaries, key=lambda s: (s["crashes"], -s["completeness_mean"]))


def freeze(name: str, best: dict, flats: int) -> Path:
    header = (
        f"{name}: frozen by experiments/tune_planners.py on flat:validation:{flats}\n"
        "(known poses, start 0, 0.99 goal, 500 actions): the grid point with the shortest\n"
        "total path to 95 % among those with no crash, mean completeness >= 97 % and\n"
        "every run reaching 95 %\n"
        f"({best['to_95_total_m']} m over {best['runs']} flats, completeness "
        f"{best['completeness_mean']}, {best['decision_ms_mean']} ms per decision)."
    )
    path = FROZEN_DIR / f"{name}.toml"
    path.write_text(to_toml(best["params"], header))
    return path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--flats", type=int, default=16, help="the first N validation flats")
    p.add_argument("--first", type=int, default=100, help="the first validation seed")
    p.add_argument("--planners", default=",".join(planner_names()))
    p.add_argument("--jobs", type=int, default=1, help="processes")
    p.add_argument("--out", type=Path, default=Path("results/planners/tuning.json"))
    p.add_argument("--freeze", action="store_true", help="write configs/planners/<name>.toml")
    args = p.parse_args()
    seeds = range(args.first, args.first + args.flats)
    if any(split_of(s) != "validation" for s in seeds):
        raise ConfigError(f"tune on validation flats (seeds 100-199) only, not {list(seeds)}")
    names = [n.strip() for n in args.planners.split(",") if n.strip()]
    jobs = [(n, pt, f"flat:{s}") for n in names for pt in points(n) for s in seeds]
    t0, rows = time.time(), []
    with ProcessPoolExecutor(args.jobs) as pool:
        for k, row in enumerate(pool.map(run, jobs, chunksize=4), 1):
            rows.append(row)
            print(f"[{k}/{len(jobs)} {time.time() - t0:.0f}s] {row}", file=sys.stderr)
    doc = {"flats": args.flats, "first_seed": args.first, "goal": GOAL, "mark": MARK}
    if args.out.is_file():  # keep the planners not run again now
        old = json.loads(args.out.read_text())
        if (old["flats"], old["first_seed"]) == (args.flats, args.first):
            doc["planners"] = {k: v for k, v in old["planners"].items() if k not in names}
            doc["runs"] = [r for r in old["runs"] if r["planner"] not in names]
    doc.setdefault("planners", {})
    for name in names:
        sums = []
        for pt in points(name):
            mine = [r for r in rows if r["planner"] == name and r["params"] == pt]
            sums.append({"params": pt, **summarise(mine)})
        best = choose(sums)
        if edge := at_edge(name, best["params"]):
            print(f"{name}: chosen at the grid's edge in {', '.join(edge)}", file=sys.stderr)
        doc["planners"][name] = {
            "grid": GRIDS[name],
            "points": sums,
            "chosen": best,
            "sweep_s": round(time.time() - t0, 1),  # with the others run at the same time
        }
    for name, entry in doc["planners"].items():  # the kept ones, chosen by today's rule
        entry["chosen"] = choose(entry["points"])
        if args.freeze:
            print(
                f"{name}: {entry['chosen']} -> {freeze(name, entry['chosen'], args.flats)}",
                file=sys.stderr,
            )
    doc["runs"] = doc.get("runs", []) + rows
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1))
    print(json.dumps({n: d["chosen"] for n, d in doc["planners"].items()}))


if __name__ == "__main__":
    main()
