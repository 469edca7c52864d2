"""How much would information gain per metre gain from knowing the gain?

Info-gain scores a frontier by the unknown cells a scan from its goal would
see on the current map, where unknown cells do not stop a ray: an optimistic
guess. Here the same rule scores by what the scan would really see: rays
stopped by the true walls, counting the cells the robot's map does not know
yet. If that is much shorter, a model that predicts the unseen map from the
seen part (the lever the issue names) is worth training; if not, the gain is
not where info-gain loses its path.

Known poses, start 0, a 0.95 goal, validation flats only:

    python experiments/oracle_gain.py --flats 16 --decays 0.05,0.1,0.2
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from curiosity_mapper.actors.env import EnvConfig
from curiosity_mapper.actors.explorer import LinearScorer, info_gain_weights, make_chooser
from curiosity_mapper.actors.explorer.chooser import candidate_features
from curiosity_mapper.actors.planners.kernels import visible_unknown
from curiosity_mapper.wiring import make_env

MARK = 0.95


def true_walls_on(grid, world) -> np.ndarray:
    """The world's solid cells resampled onto ``grid`` (cell centres)."""
    h, w = grid.hits.shape
    ox, oy = grid.origin
    xs = ox + (np.arange(w) + 0.5) * grid.resolution
    ys = oy + (np.arange(h) + 0.5) * grid.resolution
    wx = np.floor((xs - world.origin[0]) / world.resolution).astype(int)
    wy = np.floor((ys - world.origin[1]) / world.resolution).astype(int)
    wh, ww = world.solid.shape
    inside = (wy[:, None] >= 0) & (wy[:, None] < wh) & (wx[None, :] >= 0) & (wx[None, :] < ww)
    solid = np.ones((h, w), dtype=bool)
    yy = np.clip(wy, 0, wh - 1)[:, None]
    xx = np.clip(wx, 0, ww - 1)[None, :]
    solid[inside] = world.solid[yy, xx].astype(bool)[inside]
    return solid


def oracle_chooser(env, decay: float):
    chooser = make_chooser(env, LinearScorer(info_gain_weights(decay)))

    def features(frontiers, view, pose):
        c, res = chooser.cfg, view.resolution
        walls = true_walls_on(view.grid, env.world)
        gains = np.array(
            [
                visible_unknown(view.known, walls, f.goal[0], f.goal[1], c.rays, c.scan_range / res)
                for f in frontiers
            ],
            dtype=np.float64,
        )
        path = np.array([view.dist[f.goal] * res for f in frontiers])
        size = np.array([f.size * res for f in frontiers], dtype=np.float64)
        goals = np.array([view.cell_xy(f.goal) for f in frontiers])
        return candidate_features(gains * res * res, path, size, goals, pose, chooser.goal_xy)

    chooser.features = features
    return chooser


def run(job) -> dict:
    kind, decay, world = job
    env = make_env(EnvConfig(world=world, pose_source="truth", completeness_goal=MARK))
    policy = (
        oracle_chooser(env, decay)
        if kind == "oracle"
        else make_chooser(env, LinearScorer(info_gain_weights(decay)))
    )
    obs, info = env.reset(seed=0, options={"start": 0})
    policy.reset()
    done = False
    while not done:
        action = policy(obs)
        if policy.finished:
            break
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    env.close()
    return {
        "kind": kind,
        "decay": decay,
        "world": world,
        "to_95_m": round(float(info["trajectory_length"]), 3),
        "reached_95": bool(info["completeness"] >= MARK),
        "crashed": bool(info["crashed"]),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--flats", type=int, default=16)
    p.add_argument("--decays", default="0.05,0.1,0.2")
    p.add_argument("--jobs", type=int, default=1)
    args = p.parse_args()
    worlds = [f"flat:{100 + k}" for k in range(args.flats)]
    decays = [float(d) for d in args.decays.split(",")]
    jobs = [(k, d, w) for k in ("estimate", "oracle") for d in decays for w in worlds]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(run, jobs))
    summary = {}
    for kind in ("estimate", "oracle"):
        for d in decays:
            mine = [r for r in rows if r["kind"] == kind and r["decay"] == d]
            summary[f"{kind} decay {d}"] = {
                "to_95_total_m": round(sum(r["to_95_m"] for r in mine), 1),
                "failed": sum((not r["reached_95"]) or r["crashed"] for r in mine),
            }
            print(kind, d, summary[f"{kind} decay {d}"], file=sys.stderr)
    print(json.dumps({"summary": summary, "runs": rows}))


if __name__ == "__main__":
    main()
