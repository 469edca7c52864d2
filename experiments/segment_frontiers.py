"""Does the tour gain from frontier pieces instead of whole clusters?

A frontier cluster's goal is its reachable free neighbour nearest its
centroid. On validation flats 150-153 the clusters the shipped explorer
drove to had a median length of 4.6 m (p90 22 m), and their goal lay
0.96 m of path beyond the cluster's nearest reachable cell on average. This
probe cuts every cluster into its cells' pieces on a world-fixed grid of
``--seg`` metre blocks, each piece a candidate with its own goal, size and
features (a piece shorter than the planners' 0.5 m is dropped unless it is
its cluster's largest), and drives the shipped model and rule over them.

Validation flats only, start 0, known poses, a 0.95 goal, paired against
nearest and info-gain (``--seg 0``: the shipped candidates):

    python experiments/segment_frontiers.py --first 100 --flats 100 --seg 0,1,1.5,2 --jobs 2
"""

from __future__ import annotations

import argparse
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episodes import against_references, geomean_over, probe_arguments, probe_run, report  # noqa: E402

from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.explorer import explorer_policy  # noqa: E402
from curiosity_mapper.actors.planners import make_planner  # noqa: E402
from curiosity_mapper.actors.planners.base import (  # noqa: E402
    Frontier,
    _blacklisted,
    frontier_cells,
    label_frontiers,
)
from curiosity_mapper.actors.planners.kernels import cluster_goals  # noqa: E402
from curiosity_mapper.common.process import use_one_thread  # noqa: E402
from curiosity_mapper.wiring import make_env  # noqa: E402

MARK = 0.95


def pieces(labels: np.ndarray, block: int) -> tuple[np.ndarray, int, np.ndarray]:
    """Each cluster of ``labels`` (-1: none) cut by a grid of ``block``-cell
    squares: the pieces' labels, their count, and each piece's cluster."""
    h, w = labels.shape
    ys, xs = np.nonzero(labels >= 0)
    nby, nbx = h // block + 1, w // block + 1
    key = (labels[ys, xs].astype(np.int64) * nby + ys // block) * nbx + xs // block
    keys, piece = np.unique(key, return_inverse=True)
    out = np.full((h, w), -1, np.int32)
    out[ys, xs] = piece
    return out, len(keys), keys // (nby * nbx)


def piece_candidates(planner, view, seg_m: float) -> list[Frontier]:
    """The planner's candidates with every cluster cut into pieces."""
    grid, res = view.grid, view.resolution
    (ox, oy), min_size = grid.origin, planner.cfg.min_frontier_size
    labels, count = label_frontiers(frontier_cells(view.free, view.known))
    seg, n, cluster = pieces(labels, max(1, round(seg_m / res)))
    cells, sx, sy, goal, near = cluster_goals(seg, n, view.dist, ox, oy, res)
    long_enough = np.bincount(cluster, weights=cells, minlength=count)[cluster] * res >= min_size
    keep = long_enough & (cells * res >= min_size)
    for k in np.unique(cluster[long_enough & ~keep]):
        mine = np.nonzero(cluster == k)[0]
        if not keep[mine].any():
            keep[mine[np.argmax(cells[mine])]] = True
    found, planner.unreachable = [], 0
    for k in np.nonzero(keep)[0]:
        gy, gx = int(goal[k, 0]), int(goal[k, 1])
        if gy < 0:
            planner.unreachable += 1
        elif not _blacklisted(ox + (gx + 0.5) * res, oy + (gy + 0.5) * res, planner.blacklist):
            c = int(cells[k])
            centroid = (ox + (sx[k] / c + 0.5) * res, oy + (sy[k] / c + 0.5) * res)
            found.append(Frontier(c, centroid, (gy, gx), float(near[k]) * res, math.nan))
    return found


def evaluate_one(job):
    flat, kind, seg_m, model = job
    env = make_env(EnvConfig(world=f"flat:{flat}", pose_source="truth", completeness_goal=MARK))
    use_one_thread()  # torch's and numba's: an RBPF update would reset torch's
    if kind in ("nearest", "info-gain"):
        policy = make_planner(kind, env)
    else:
        policy = explorer_policy(model, env)
        if seg_m > 0:
            policy.candidates = lambda view: piece_candidates(policy, view, seg_m)
    row = probe_run(env, policy, MARK)
    return {"flat": flat, "kind": kind, "seg": seg_m, **row}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    probe_arguments(p, model="results/policies/explorer.pt")
    p.add_argument("--seg", default="0,1.5", help="comma list: block sizes, m (0: whole clusters)")
    args = p.parse_args()
    flats = range(args.first, args.first + args.flats)
    kinds = [("nearest", 0.0), ("info-gain", 0.0)] + [
        ("explorer", float(s)) for s in args.seg.split(",")
    ]
    jobs = [(f, k, s, args.model) for k, s in kinds for f in flats]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(evaluate_one, jobs))
    whole = {r["flat"]: r["m"] for r in rows if r["kind"] == "explorer" and r["seg"] == 0}
    out = []
    for kind, seg in kinds[1:]:
        runs = [r for r in rows if (r["kind"], r["seg"]) == (kind, seg)]
        line = {"kind": kind, "seg": seg, **against_references(runs, rows)}
        if kind == "explorer" and whole and seg > 0:
            line["vs_whole_clusters"] = geomean_over(runs, whole)
        out.append(line)
    report(out, rows, args.json)


if __name__ == "__main__":
    main()
