"""What a goal that counts only the map's own footprint would change: one
run per world and policy under the RBPF with the goal out of the way (1.0),
the explored stop 30 and 500 actions, and per action three counts of the
RBPF's best map against the world's footprint size:

- ``rbpf``: its known cells anywhere (what the protocol's 0.99 goal reads);
- ``own``: its own footprint, the free cells 4-connected to the robot's
  estimated cell and the known non-free cells 8-touching them (the
  contract's footprint, taken on the map instead of the world);
- ``true``: its known cells inside the world's footprint (what compare reports).

For each goal (``rbpf`` >= 0.99, ``own`` >= 0.99) the run is cut where the
goal is first met (or where it ended), and the line gives the true
completeness and the path there. One JSON line per run, then the means.

    python experiments/goal_count.py info-gain,results/policies/explorer.pt flat:validation:20

Validation worlds only (it refuses env2, env3 and test or final flats).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy import ndimage

from curiosity_mapper.common.catalog import expand_worlds
from curiosity_mapper.common.world import dilate8
from curiosity_mapper.evaluate import make_policy
from curiosity_mapper.validate import check_validation_only

sys.path.insert(0, str(Path(__file__).resolve().parent))
from episodes import drive  # noqa: E402
from stop_gap import GOAL, print_runs, protocol_env, shares  # noqa: E402

KEYS = ("true", "path_m")
FOUR = ndimage.generate_binary_structure(2, 1)


def own_footprint_cells(grid, pose) -> int:
    """Cells of the map's own footprint seen from ``pose`` (x, y)."""
    known = grid.known()
    free = known & ~grid.occupied()
    h, w = free.shape
    ix = int(np.floor((pose[0] - grid.origin[0]) / grid.resolution))
    iy = int(np.floor((pose[1] - grid.origin[1]) / grid.resolution))
    if not (0 <= iy < h and 0 <= ix < w) or not free[iy, ix]:
        return 0
    # one labelling per action: scipy's, where common.world.flood_fill's
    # repeated dilation takes 27 ms on the small house (scipy 1.1 ms)
    labels, _ = ndimage.label(free, structure=FOUR)
    reach = labels == labels[iy, ix]
    touching = dilate8(reach) & known & ~free  # the contract's rule (World.footprint)
    return int(reach.sum() + touching.sum())


def counts(env) -> tuple[float, float, float]:
    grid = env.pose_source.map()
    split = shares(env.world, grid, env.start_index)
    own = own_footprint_cells(grid, env.estimates[-1])
    return split["estimate"], own / env.world.footprint_cells(env.start_index), split["true"]


def cut(rows: list, column: int) -> dict:
    """The run cut at the first row whose ``column`` reaches the goal."""
    at = next((i for i, r in enumerate(rows) if r[column] >= GOAL), len(rows) - 1)
    return {"true": round(rows[at][3], 4), "path_m": round(rows[at][0], 2), "actions": at}


def run(spec: str, world: str, start: int) -> dict:
    env = protocol_env(world, goal=1.0)
    rows = []

    def record(env) -> None:
        rows.append((env.length, *counts(env)))

    policy = make_policy(spec, env, 1000 * start)
    info, _ = drive(env, policy, start, 1000 * start, until_finished=False, each_step=record)
    env.close()
    return {
        "policy": spec,
        "world": world,
        "start": start,
        "crashed": bool(info["crashed"]),
        "rbpf_goal": cut(rows, 1),
        "own_goal": cut(rows, 2),
        "end": {"true": round(rows[-1][3], 4), "path_m": round(rows[-1][0], 2)},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("policies", help="comma list: planner names or policy files")
    ap.add_argument("worlds", help="comma list of validation worlds")
    ap.add_argument("--starts", type=int, default=1, help="the first K starts of each world")
    args = ap.parse_args()
    worlds = expand_worlds(args.worlds)
    check_validation_only(worlds)
    rows = print_runs(worlds, args.starts, args.policies.split(","), run)
    for spec in args.policies.split(","):
        mine = [r for r in rows if r["policy"] == spec]
        means = {
            goal: {
                k: round(float(np.mean([r[goal][k] for r in mine])), 4) for k in ("true", "path_m")
            }
            for goal in ("rbpf_goal", "own_goal", "end")
        }
        print(json.dumps({"policy": spec, "runs": len(mine), **means}))


if __name__ == "__main__":
    main()
