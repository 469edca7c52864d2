"""``compare``: several policies on the same worlds, starts and stopping rule."""

from __future__ import annotations

import json
import os
from pathlib import Path

from curiosity_mapper.cli.base import add_json, add_run_grid, log
from curiosity_mapper.common.errors import RunFailed


def add_commands(commands) -> None:
    commands.add(
        "compare",
        "policies and planners on the same worlds and starts: a table, JSON, plots, "
        "paired ratios with 95 %% bootstrap intervals",
        _add_compare,
    )


def _add_compare(p) -> None:
    p.add_argument(
        "--policies",
        required=True,
        help="comma list: planner names (nearest, explore-lite, distance-advantage, info-gain, "
        "tsp; frontier = explore-lite), random, or policy files",
    )
    p.add_argument(
        "--worlds",
        required=True,
        help="comma list; each item is one set: flat:test:50, flat:validation:N, env1-3, "
        "flat:SEED or a map_server YAML; a+b joins worlds into one set (env2+env3)",
    )
    add_run_grid(p, runs=1)
    p.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="processes (1: in this one; default: the CPU count, %(default)s)",
    )
    p.add_argument("--reference", default=None, help="the ratios' reference (default: the first)")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs/compare"),
        help="files and cache (default: %(default)s)",
    )
    p.add_argument(
        "--max-actions", type=int, default=500, help="a run's action budget (default: %(default)s)"
    )
    p.add_argument(
        "--explored-stop",
        type=int,
        default=30,
        metavar="N",
        help="a run ends after N actions in a row with no reachable frontier "
        "(default: %(default)s)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--no-shipped",
        action="store_true",
        help="run every job, also those whose results the repository's results/compare holds",
    )
    p.add_argument(
        "--no-tours",
        action="store_true",
        help="leave out the oracle reference tour and the lower bound",
    )
    add_json(p)
    p.set_defaults(handler=_run_compare)


def _run_compare(args) -> None:
    from curiosity_mapper.compare import Protocol, compare

    protocol = Protocol(
        poses=args.poses,
        explored_stop=args.explored_stop,
        max_actions=args.max_actions,
        seed=args.seed,
    )
    doc = compare(
        [s.strip() for s in args.policies.split(",") if s.strip()],
        args.worlds,
        args.starts,
        args.runs,
        protocol,
        args.workers,
        args.reference,
        args.out,
        log=log,
        tours=not args.no_tours,
        reuse_shipped=not args.no_shipped,
    )
    if args.json:
        print(json.dumps(doc), flush=True)
    else:
        print(Path(doc["files"]["markdown"]).read_text(), end="")
    if doc["failures"]:
        worlds = sorted({f["world"] for f in doc["failures"]})
        raise RunFailed(f"{len(doc['failures'])} failure(s), on {', '.join(worlds)}")
