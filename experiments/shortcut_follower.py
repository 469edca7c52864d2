"""How much of a planner's path is the grid's, not the choice's?

The planners drive an 8-connected Dijkstra path that pays 5 x near walls,
smoothed only by pure pursuit's 0.35 m lookahead. Here the same info-gain
rule drives a string-pulled path instead: from each path cell, the farthest
later cell reachable in a straight line whose every cell keeps ``--clear``
metres from the walls (or as much as the grid path kept there). The choice
of goal is untouched. Validation flats only:

    python experiments/shortcut_follower.py --flats 16 --jobs 2
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episodes import run_row, summary  # noqa: E402

from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.planners import make_planner  # noqa: E402
from curiosity_mapper.common.planning import wall_distance  # noqa: E402
from curiosity_mapper.wiring import make_env  # noqa: E402

MARK = 0.95


def segment_clear(clear, a, b, need) -> bool:
    """Every cell on the straight line from cell ``a`` to ``b`` has clearance >= ``need``."""
    n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1])) * 2) + 1
    for t in np.linspace(0.0, 1.0, n + 1):
        y = int(round(a[0] + t * (b[0] - a[0])))
        x = int(round(a[1] + t * (b[1] - a[1])))
        if clear[y, x] < need:
            return False
    return True


def string_pull(cells, clear, need) -> list:
    """Line-of-sight shortcut of a cell path: from each kept cell, extend the
    straight segment along the path while it stays clear."""
    out, i = [cells[0]], 0
    while i < len(cells) - 1:
        j, lo = i + 1, min(need, clear[cells[i]], clear[cells[i + 1]])
        for k in range(i + 2, len(cells)):
            lo = min(lo, clear[cells[k]])
            if not segment_clear(clear, cells[i], cells[k], lo):
                break
            j = k
        out.append(cells[j])
        i = j
    return out


def densify(points: np.ndarray, step: float) -> np.ndarray:
    out = [points[0]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(int(math.ceil(np.hypot(*(b - a)) / step)), 1)
        out.extend(a + (b - a) * (i / n) for i in range(1, n + 1))
    return np.array(out)


def shortcut(policy, need: float):
    """Wrap ``policy``'s replan so that its path is string-pulled."""
    base_map, base_replan = policy.planning_map, policy._replan

    def planning_map(grid, pose):
        view = base_map(grid, pose)
        policy._view = view
        return view

    def replan(pose):
        base_replan(pose)
        path = policy.follower.path
        if len(path) < 3:
            return
        view = policy._view
        res, (ox, oy) = view.resolution, view.grid.origin
        clear = wall_distance(view.walls.astype(np.uint8), res, int(math.ceil(1.0 / res)))
        cells = [(int((y - oy) / res), int((x - ox) / res)) for x, y in path]
        pulled = string_pull(cells, clear, need)
        pts = np.array([((x + 0.5) * res + ox, (y + 0.5) * res + oy) for y, x in pulled])
        pts = densify(pts, res)
        policy.follower.set_path(pts)
        steps = np.hypot(*np.diff(pts, axis=0).T)
        policy._path_left = np.concatenate([np.cumsum(steps[::-1])[::-1], [0.0]])

    policy.planning_map, policy._replan = planning_map, replan
    return policy


def run(job) -> dict:
    name, world, start, pull, need, poses = job
    env = make_env(EnvConfig(world=world, pose_source=poses, completeness_goal=0.99))
    policy = make_planner(name, env)
    if pull:
        shortcut(policy, need)
    return {"pull": pull, "world": world, **run_row(env, policy, start, MARK)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--planner", default="info-gain")
    p.add_argument("--flats", type=int, default=16)
    p.add_argument("--starts", type=int, default=1)
    p.add_argument("--clear", type=float, default=0.45, help="m a shortcut keeps from walls")
    p.add_argument("--poses", default="truth", choices=["truth", "rbpf"])
    p.add_argument("--jobs", type=int, default=1)
    args = p.parse_args()
    worlds = [f"flat:{100 + i}" for i in range(args.flats)]
    jobs = [
        (args.planner, w, k, pull, args.clear, args.poses)
        for pull in (False, True)
        for w in worlds
        for k in range(args.starts)
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(run, jobs))
    out = {"planner": args.planner, "clear": args.clear, "poses": args.poses}
    key = {(r["world"], r["start"]): r for r in rows if not r["pull"]}
    ratios = [r["to_95_m"] / key[(r["world"], r["start"])]["to_95_m"] for r in rows if r["pull"]]
    for pull in (False, True):
        mine = [r for r in rows if r["pull"] == pull]
        out["pulled" if pull else "grid"] = summary(mine)
    out["ratio_geomean"] = round(float(np.exp(np.mean(np.log(ratios)))), 4)
    print(json.dumps({k: v for k, v in out.items()}), file=sys.stderr)
    print(json.dumps({**out, "runs": rows}))


if __name__ == "__main__":
    main()
