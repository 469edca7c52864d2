"""Why distance advantage barely beats nearest frontier here: the same
validation flats as ``tune_planners.py`` (known poses, start 0, 0.99 goal),
both rules at their frozen parameters, with this project's 10 m LiDAR and with
the authors' 4.5 m, each at our replan period and replanning at every action
(as the authors' reproduction does).

    python experiments/da_vs_nearest.py --flats 16 --out results/planners/da_vs_nearest.json

Prints, per setting, the total path to 95 % and to the end of the run for
each rule and DA's ratio to nearest.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episodes import drive  # noqa: E402
from tune_planners import GOAL, MARK  # noqa: E402

from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.planners import make_planner  # noqa: E402
from curiosity_mapper.common.robot import LidarConfig  # noqa: E402
from curiosity_mapper.common.sim import SimConfig  # noqa: E402
from curiosity_mapper.wiring import make_env  # noqa: E402


def run(name: str, world: str, lidar_range: float, replan_every: int | None) -> dict:
    sim = replace(SimConfig(), lidar=replace(LidarConfig(), max_range=lidar_range))
    env = make_env(EnvConfig(world=world, pose_source="truth", completeness_goal=GOAL, sim=sim))
    overrides = {} if replan_every is None else {"replan_every": replan_every}
    info, to_mark = drive(env, make_planner(name, env, **overrides), mark=MARK)
    length = float(info["trajectory_length"])
    env.close()
    return {
        "to_95_m": to_mark if to_mark is not None else length,
        "length_m": length,
        "crashed": bool(info["crashed"]),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--flats", type=int, default=16)
    p.add_argument("--out", type=Path, default=Path("results/planners/da_vs_nearest.json"))
    args = p.parse_args()
    worlds = [f"flat:{s}" for s in range(100, 100 + args.flats)]  # validation only
    doc, t0 = {}, time.time()
    for lidar_range in (10.0, 4.5):
        for replan in (None, 1):
            key = f"lidar {lidar_range} m, replan {'frozen' if replan is None else 'every action'}"
            totals = {}
            for name in ("nearest", "distance-advantage"):
                runs = [run(name, w, lidar_range, replan) for w in worlds]
                totals[name] = {
                    "to_95_m": round(sum(r["to_95_m"] for r in runs), 1),
                    "length_m": round(sum(r["length_m"] for r in runs), 1),
                    "crashes": sum(r["crashed"] for r in runs),
                }
            ratio = totals["distance-advantage"]["to_95_m"] / totals["nearest"]["to_95_m"]
            doc[key] = {**totals, "da_over_nearest_to_95": round(ratio, 3)}
            print(f"[{time.time() - t0:.0f}s] {key}: {doc[key]}", file=sys.stderr)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1))
    print(json.dumps(doc))


if __name__ == "__main__":
    main()
