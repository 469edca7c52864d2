"""Why a run ended by the goal stands below the goal: where the RBPF's known
cells lie when it counts 99 % of the footprint. One policy, the compare
protocol (RBPF, goal 0.99, explored stop 30, 500 actions), one run per world
and start; one JSON line per run, then their means.

    python experiments/stop_gap.py results/policies/explorer.pt \
        aws-bookstore,aws-small-house --starts 4

Per run, as shares of the world's footprint (``World.footprint``: the free
cells reachable from the start and the walls that touch them):

- ``estimate``: the RBPF's own completeness, known cells of its best map
  anywhere (what the goal reads);
- ``true``: its known cells inside the footprint (what compare reports);
- ``outside_occupied``: known cells on the world's walls beyond the footprint
  (wall interiors, shelves' far sides);
- ``outside_free``: known cells on free floor outside the footprint (seen
  through an opening it cannot reach);
- ``outside_unknown``: known cells on what the world's map leaves unknown
  (outside the building) or beyond its extent;
- ``truth_pose_true``: the same episode's ``true`` when its scans, every
  one (the RBPF skips some), are laid at the simulator's poses instead:
  what the robot saw, registered perfectly.

Validation worlds only (it refuses env2, env3 and test or final flats).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from curiosity_mapper.actors.env import EnvConfig
from curiosity_mapper.common.catalog import expand_worlds
from curiosity_mapper.common.occupancy import OccupancyGrid, aligned_masks
from curiosity_mapper.common.world import FREE, OCCUPIED, UNKNOWN
from curiosity_mapper.evaluate import make_policy
from curiosity_mapper.validate import check_validation_only
from curiosity_mapper.wiring import make_env

sys.path.insert(0, str(Path(__file__).resolve().parent))
from episodes import drive  # noqa: E402

GOAL = 0.99  # the compare protocol's


def protocol_env(world: str, goal: float = GOAL):
    """The compare protocol's env on ``world``: RBPF poses, explored stop 30,
    500 actions, and ``goal``."""
    return make_env(
        EnvConfig(
            world=world,
            pose_source="rbpf",
            completeness_goal=goal,
            explored_stop=30,
            max_actions=500,
        )
    )


def print_runs(worlds: list[str], starts: int, specs: list[str], run) -> list[dict]:
    """``run(spec, world, start)`` for every world, start and spec, each row
    printed as one JSON line when it ends."""
    rows = []
    for world in worlds:
        for start in range(starts):
            for spec in specs:
                rows.append(run(spec, world, start))
                print(json.dumps(rows[-1]), flush=True)
    return rows


def shares(world, grid, start: int) -> dict:
    fp = world.footprint(start)
    n = fp.sum()
    known, _ = aligned_masks(world, grid)
    anywhere = int((grid.visits > 0).sum())
    beyond = anywhere - int(known.sum())  # outside the world's extent
    return {
        "estimate": float(anywhere / n),
        "true": float((known & fp).sum() / n),
        "outside_occupied": float((known & ~fp & (world.cells == OCCUPIED)).sum() / n),
        "outside_free": float((known & ~fp & (world.cells == FREE)).sum() / n),
        "outside_unknown": float(((known & ~fp & (world.cells == UNKNOWN)).sum() + beyond) / n),
    }


def replay_at_truth(env, trajectory, scans) -> OccupancyGrid:
    """The run's scans laid at the simulator's poses into an empty grid
    of the RBPF map's size."""
    slam = env.pose_source.map()
    grid = OccupancyGrid(slam.hits.shape, slam.resolution, slam.origin)
    lidar = env.cfg.sim.lidar
    for pose, ranges in zip(trajectory, scans, strict=True):
        grid.integrate(pose, ranges, env.sim.offsets, lidar.max_range, lidar.max_range)
    return grid


def run(policy_file: str, world: str, start: int) -> dict:
    env = protocol_env(world)
    poses, scans = [], []

    def record(env) -> None:
        poses.append(env.sim.pose.copy())
        scans.append(env.sim.ranges.copy())

    policy = make_policy(policy_file, env, 1000 * start)
    info, _ = drive(env, policy, start, 1000 * start, until_finished=False, each_step=record)
    out = {"world": world, "start": start, "actions": env.actions, "crashed": info["crashed"]}
    out.update(shares(env.world, env.pose_source.map(), start))
    out["truth_pose_true"] = shares(env.world, replay_at_truth(env, poses, scans), start)["true"]
    out["ended_by_goal"] = bool(info["completeness"] >= GOAL and not info["crashed"])
    env.close()
    return {k: round(v, 4) if isinstance(v, float) else v for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("policy")
    ap.add_argument("worlds", help="comma list of validation worlds")
    ap.add_argument("--starts", type=int, default=1)
    args = ap.parse_args()
    worlds = expand_worlds(args.worlds)
    check_validation_only(worlds)
    rows = print_runs(worlds, args.starts, [args.policy], run)
    keys = ["estimate", "true", "outside_occupied", "outside_free", "outside_unknown"]
    keys.append("truth_pose_true")
    means = {k: round(float(np.mean([r[k] for r in rows])), 4) for k in keys}
    print(json.dumps({"runs": len(rows), **means}))


if __name__ == "__main__":
    main()
