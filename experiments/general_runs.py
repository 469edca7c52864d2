"""The general runs' tables from the files each run commits (results/general/runN/).

    python experiments/general_runs.py valsum results/general/run17 results/general/run11 \
        --band 10-50 --band 60-100 --band 100-100
    python experiments/general_runs.py epstats results/general/run17 results/general/run11
    python experiments/general_runs.py score results/general/run17/finalists/run17_s1.json
    python experiments/general_runs.py paths results/general/run18/oracle results/general/run17 \
        --frontier results/general/run17/path_budget_run17_s1.json

- ``valsum``: validation sums over the seeds of each run (sN/validation.json)
  in bands of learner updates (k), then per snapshot the first run against
  the second;
- ``epstats``: training episodes per 20k env steps, per seed (sN/episodes.csv):
  episodes, crash, stop (ended early, neither crashed nor at 99 %) and limit
  shares, mean completeness; the first run against the second;
- ``score``: evaluate JSON files as completeness, crashes, score (completeness
  - 0.5 x crash rate, the shipping rule's) and path;
- ``paths``: per snapshot and seed, validation completeness, crashes, runs at
  the limit and the path as a multiple of frontier's on the same flats (the
  sum of metres over the sum of frontier's, from a ``experiments/path_budget.py``
  JSON made on those flats).
"""

from __future__ import annotations

import argparse
import csv
import json
from collections import defaultdict
from pathlib import Path


def snapshots(run: Path) -> dict[int, dict[int, dict]]:
    """updates -> seed -> that seed's validation entry."""
    per: dict[int, dict[int, dict]] = {}
    for path in sorted(run.glob("s*/validation.json")):
        seed = int(path.parent.name[1:])
        for snap in json.loads(path.read_text())["snapshots"]:
            per.setdefault(int(snap["updates"]), {})[seed] = snap
    return per


def band(per: dict[int, dict[int, dict]], lo: int, hi: int) -> tuple[float, int, int, int]:
    snaps = [v for u, d in per.items() if lo <= u <= hi for v in d.values()]
    n = sum(s["runs"] for s in snaps)
    compl = 100 * sum(s["completeness_mean"] * s["runs"] for s in snaps) / max(1, n)
    return compl, sum(s["crashes"] for s in snaps), sum(s.get("at_limit", 0) for s in snaps), n


def valsum(runs: list[Path], bands: list[str]) -> None:
    per = {run.name: snapshots(run) for run in runs}
    for text in bands:
        lo, hi = (1000 * int(x) for x in text.split("-"))
        parts = [
            f"{name} {c:.1f}% {cr} crashes {al} at limit /{n}"
            for name, (c, cr, al, n) in ((k, band(v, lo, hi)) for k, v in per.items())
        ]
        print(f"{lo // 1000}-{hi // 1000}k: " + " | ".join(parts))
    first, *rest = per
    other = rest[0] if rest else None
    print(f"per snapshot (sum of seeds): updates  {first} compl/crashes/limit  {other or ''}")

    def row(d: dict[int, dict]) -> str:
        c = 100 * sum(x["completeness_mean"] for x in d.values()) / max(1, len(d))
        cr = sum(x["crashes"] for x in d.values())
        al = sum(x.get("at_limit", 0) for x in d.values())
        return f"{c:5.1f} {cr:3} {al:3}"

    for u in sorted(per[first]):
        tail = f" | {row(per[other].get(u, {}))}" if other else ""
        print(f"{u:7} {row(per[first][u])}{tail}")


def episode_shares(path: Path) -> dict[int, list]:
    """20k-env-step bin -> [episodes, crashed, stopped early, at the limit, completeness sum]."""
    bins: dict[int, list] = defaultdict(lambda: [0, 0, 0, 0, 0.0])
    steps = 0
    for r in csv.DictReader(path.open()):
        steps += int(r["actions"])
        t = bins[steps // 20000]
        crashed, actions = r["crashed"] == "True", int(r["actions"])
        t[0] += 1
        t[1] += crashed
        t[2] += not crashed and float(r["completeness"]) < 0.99 and actions < 500
        t[3] += actions >= 500
        t[4] += float(r["completeness"])
    return bins


def epstats(run: Path, against: Path) -> None:
    for path in sorted(run.glob("s*/episodes.csv")):
        seed = path.parent.name
        a = episode_shares(path)
        c = episode_shares(against / seed / "episodes.csv")
        print(
            f"seed {seed[1:]}: steps | {run.name} eps crash% stop% limit% compl | "
            f"{against.name} eps crash% stop% limit% compl"
        )

        def cols(x: list) -> str:
            n = max(1, x[0])
            shares = " ".join(f"{100 * v / n:5.1f}" for v in x[1:])
            return f"{x[0]:4} {shares}"

        for k in sorted(a):
            print(f"  {20 * k:>3}k | {cols(a[k])} | {cols(c.get(k, [0, 0, 0, 0, 0.0]))}")


def score(paths: list[Path]) -> None:
    for p in paths:
        d = json.loads(p.read_text())
        n = len(d["per_world"]) * d["starts"] * d["runs_per_start"]
        c, cr = 100 * d["completeness_mean"], d["crashes"]
        print(
            f"{p}: {c:.1f} %, {cr} crashes of {n}, score {c - 50 * cr / n:.1f}, "
            f"path {d['length_mean']:.1f} m"
        )


def paths(runs: list[Path], frontier: Path) -> None:
    ref = {r["world"]: r["frontier_m"] for r in json.loads(frontier.read_text())["rows"]}
    for run in runs:
        for updates, seeds in sorted(snapshots(run).items()):
            for seed, e in sorted(seeds.items()):
                missing = sorted({r["world"] for r in e["per_run"]} - set(ref))
                if missing:
                    raise SystemExit(f"{frontier} has no frontier path for {', '.join(missing)}")
                metres = sum(r["length_m"] for r in e["per_run"])
                base = sum(ref[r["world"]] for r in e["per_run"])
                print(
                    f"{run.name} s{seed} {updates // 1000:>4}k: "
                    f"{100 * e['completeness_mean']:5.1f} %, {e['crashes']:>2} crashes, "
                    f"{e.get('at_limit', 0):>2} at the limit /{e['runs']}, "
                    f"path {metres / base:.2f} x frontier's"
                )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    v = sub.add_parser("valsum", help="validation sums per band of updates")
    v.add_argument("runs", nargs="+", type=Path)
    v.add_argument("--band", action="append", default=[], help="LO-HI, thousands of updates")
    e = sub.add_parser("epstats", help="training-episode shares per 20k env steps")
    e.add_argument("run", type=Path)
    e.add_argument("against", type=Path)
    s = sub.add_parser("score", help="finalist scores of evaluate JSON files")
    s.add_argument("files", nargs="+", type=Path)
    p = sub.add_parser("paths", help="validation paths as multiples of frontier's")
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--frontier", type=Path, required=True, help="a path_budget.py JSON")
    args = ap.parse_args()
    if args.what == "valsum":
        valsum(args.runs, args.band or ["10-50", "60-110", "120-130"])
    elif args.what == "epstats":
        epstats(args.run, args.against)
    elif args.what == "paths":
        paths(args.runs, args.frontier)
    else:
        score(args.files)


if __name__ == "__main__":
    main()
