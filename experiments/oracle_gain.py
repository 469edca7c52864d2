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
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episodes import drive  # noqa: E402

from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.explorer import LinearScorer, info_gain_weights, make_chooser  # noqa: E402
from curiosity_mapper.wiring import make_env  # noqa: E402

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
    """Info-gain's rule with a scan stopped by the true walls."""
    chooser = make_chooser(env, LinearScorer(info_gain_weights(decay)))
    chooser.gain_walls = lambda view: true_walls_on(view.grid, env.world)
    return chooser


def run(job) -> dict:
    kind, decay, world = job
    env = make_env(EnvConfig(world=world, pose_source="truth", completeness_goal=MARK))
    policy = (
        oracle_chooser(env, decay)
        if kind == "oracle"
        else make_chooser(env, LinearScorer(info_gain_weights(decay)))
    )
    info, _ = drive(env, policy, mark=MARK)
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
