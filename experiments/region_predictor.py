"""Does a frontier lead anywhere? What knowing it buys, and what the learned
model of it recovers.

Many of the frontiers info-gain drives to open onto no more than a sliver of
unseen floor (the gaps an 80-beam scan leaves between its beams, a corner
behind a box). This compares, paired against nearest frontier and info-gain:

- ``rule``: info-gain's rule at ``--decays`` (every frontier judged open);
- ``oracle``: the same, told by the true world which frontiers open onto
  less than ``--tiny`` m2 (:class:`~curiosity_mapper.actors.explorer.region.
  TrueOpen`), those visited last;
- ``model``: the same, judged by an explorer file's model at ``--thresholds``
  (``curiosity-mapper train-explorer`` makes one).

Validation flats only, start 0, a 0.95 goal:

    python experiments/region_predictor.py --first 100 --flats 50 --oracle --decays 0.1,0.2,0.3
    python experiments/region_predictor.py --model runs/explorer/explorer.pt --poses rbpf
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


# -- evaluate --------------------------------------------------------------------


def evaluate_one(job):
    flat, kind, decay, tiny, model, threshold, poses = job
    env = make_env(EnvConfig(world=f"flat:{flat}", pose_source=poses, completeness_goal=MARK))
    if kind == "nearest":
        policy = make_planner("nearest", env)
    elif kind == "info-gain":
        policy = make_planner("info-gain", env)
    else:
        net = {"rule": None, "oracle": TrueOpen(env, tiny)}.get(kind)
        if kind == "model":
            torch.set_num_threads(1)
            net = load_explorer(model)[0].net
        policy = make_chooser(env, RegionRule(net, decay, threshold if kind == "model" else 0.5))
    row = probe_run(env, policy, MARK)
    return {"flat": flat, "kind": kind, "decay": decay, "threshold": threshold, **row}


def cmd_evaluate(args) -> None:
    flats = range(args.first, args.first + args.flats)
    kinds = [("nearest", 0.0, 0.0), ("info-gain", 0.0, 0.0)]
    kinds += [("rule", d, 0.0) for d in args.decays]
    if args.oracle:
        kinds += [("oracle", d, 0.0) for d in args.decays]
    if args.model:
        kinds += [("model", d, t) for d in args.decays for t in args.thresholds]
    jobs = [(f, k, d, args.tiny, args.model, t, args.poses) for k, d, t in kinds for f in flats]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(evaluate_one, jobs))
    out = []
    for k, d, t in kinds[1:]:
        rs = [r for r in rows if (r["kind"], r["decay"], r["threshold"]) == (k, d, t)]
        out.append({"kind": k, "decay": d, "threshold": t, **against_references(rs, rows)})
    report(out, rows, args.json)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    probe_arguments(p, flats=50, jobs=2, model="")
    floats = lambda s: [float(x) for x in s.split(",")]  # noqa: E731
    p.add_argument("--decays", type=floats, default=[0.2])
    p.add_argument("--thresholds", type=floats, default=[0.5])
    p.add_argument("--oracle", action="store_true")
    p.add_argument("--tiny", type=float, default=1.0, help="m2 of unseen floor")
    p.add_argument("--poses", default="truth", help="truth or rbpf")
    cmd_evaluate(p.parse_args())


if __name__ == "__main__":
    main()
