"""Past the dead ends: does a tour over the candidates that lead somewhere
beat info-gain per metre among them?

The learned explorer's rule (``RegionRule``) ranks the candidates judged
open by information gain per metre and the rest last. Even told by the true
world which are open, that greedy rule stops near 0.89 x nearest's path
(``region_predictor.py --oracle``). ``RegionRule(..., tour=n)`` orders the
``n`` nearest open candidates as the shortest open tour instead (Dijkstra
metres between them) and drives to its first node; the dead ends come
after, nearest first. Judged by the true world (``oracle``) or by an
explorer file's model (``model``); ``--greedy`` adds the greedy rule.
(The first version of this probe solved the tour with OR-Tools' routing
solver, as the ``tsp`` planner does; the rule now solves it exactly.)

Validation flats only, start 0, a 0.95 goal, paired against nearest and
info-gain:

    python experiments/open_tour.py --first 150 --flats 50 --oracle
    python experiments/open_tour.py --first 150 --flats 50 --model results/policies/explorer.pt
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episodes import against_references, probe_arguments, probe_run, report  # noqa: E402

from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.explorer import load_explorer, make_chooser  # noqa: E402
from curiosity_mapper.actors.explorer.region import RegionRule, TrueOpen  # noqa: E402
from curiosity_mapper.actors.planners import make_planner  # noqa: E402
from curiosity_mapper.wiring import make_env  # noqa: E402

MARK = 0.95


def evaluate_one(job):
    flat, kind, nodes, decay, model, poses, threshold, keep = job
    world = flat if isinstance(flat, str) else f"flat:{flat}"
    env = make_env(EnvConfig(world=world, pose_source=poses, completeness_goal=MARK))
    torch.set_num_threads(1)
    if kind in ("nearest", "info-gain"):
        policy = make_planner(kind, env)
    else:
        judge = TrueOpen(env, 1.0) if kind.startswith("oracle") else load_explorer(model)[0].net
        tour = 0 if kind.endswith("greedy") else nodes
        policy = make_chooser(env, RegionRule(judge, decay, threshold, tour, keep))
    row = probe_run(env, policy, MARK)
    return {"flat": flat, "kind": kind, "nodes": nodes, "threshold": threshold, "keep": keep, **row}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    probe_arguments(p, first=150, flats=50, model="")
    p.add_argument("--oracle", action="store_true")
    p.add_argument("--nodes", default="8", help="comma list: tour sizes")
    p.add_argument("--decay", type=float, default=0.2)
    p.add_argument("--thresholds", default="0.5", help="comma list: P(open) thresholds")
    p.add_argument("--keeps", default="0", help="comma list: the tour's keep_m")
    p.add_argument("--worlds", default="", help="comma list of worlds instead of the flats")
    p.add_argument("--greedy", action="store_true", help="also the greedy rule (RegionRule)")
    p.add_argument("--poses", default="truth", help="truth or rbpf")
    args = p.parse_args()
    flats = args.worlds.split(",") if args.worlds else range(args.first, args.first + args.flats)
    kinds = [("nearest", 0, 0.5, 0.0), ("info-gain", 0, 0.5, 0.0)]
    thresholds = [float(t) for t in args.thresholds.split(",")]
    keeps = [float(k) for k in args.keeps.split(",")]
    for judge in (["oracle"] if args.oracle else []) + (["model"] if args.model else []):
        if args.greedy:
            kinds.append((f"{judge}-greedy", 0, 0.5, 0.0))
        kinds += [
            (f"{judge}-tour", int(k), t, m)
            for k in args.nodes.split(",") for t in thresholds for m in keeps
        ]  # fmt: skip
    jobs = [
        (f, k, n, args.decay, args.model, args.poses, t, m) for k, n, t, m in kinds for f in flats
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(evaluate_one, jobs))
    out = []
    for k, n, t, m in kinds[1:]:
        rs = [r for r in rows if (r["kind"], r["nodes"], r["threshold"], r["keep"]) == (k, n, t, m)]
        out.append(
            {"kind": k, "nodes": n, "threshold": t, "keep_m": m, **against_references(rs, rows)}
        )
    report(out, rows, args.json)


if __name__ == "__main__":
    main()
