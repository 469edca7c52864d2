"""Mean validation curves of several general runs (one folder per run, sN/validation.json
per seed): completeness, crashes and runs at the action limit (the stalls) against learner
updates, in one picture; only the snapshots every seed of a run reached. A run whose
files predate the ``at_limit`` field has no stall curve.

    python experiments/compare_validation.py results/general/run2 results/general/run3 \
        --label "run 2" --label "run 3" --out results/general/run3/validation_vs_run2.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def curve(run: Path) -> dict[int, tuple[float, int, int, int | None]]:
    """updates -> (mean completeness %, crashes, runs, runs at the action limit or None)
    over the seeds that reached it."""
    per: dict[int, list[dict]] = {}
    for path in sorted(run.glob("s*/validation.json")):
        for snap in json.loads(path.read_text())["snapshots"]:
            per.setdefault(int(snap["updates"]), []).append(snap)
    return {
        u: (
            100 * sum(s["completeness_mean"] for s in snaps) / len(snaps),
            sum(s["crashes"] for s in snaps),
            sum(s["runs"] for s in snaps),
            sum(s["at_limit"] for s in snaps) if all("at_limit" in s for s in snaps) else None,
        )
        for u, snaps in sorted(per.items())
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--label", action="append", default=[])
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    labels = args.label + [str(r) for r in args.runs[len(args.label) :]]
    fig, (top, bottom, stalls) = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    for run, label in zip(args.runs, labels, strict=True):
        c = curve(run)
        if not c:
            raise SystemExit(f"no sN/validation.json under {run}")
        full = max(v[2] for v in c.values())
        c = {u: v for u, v in c.items() if v[2] == full}  # only where every seed got
        xs = [u / 1000 for u in c]
        top.plot(xs, [v[0] for v in c.values()], "o-", label=label)
        bottom.plot(xs, [100 * v[1] / v[2] for v in c.values()], "s--", label=label)
        pairs = zip(xs, c.values(), strict=True)
        limit = [(x, 100 * v[3] / v[2]) for x, v in pairs if v[3] is not None]
        if limit:
            stalls.plot(*zip(*limit, strict=True), "^:", label=label)
        print(label, {u: (round(v[0], 1), f"{v[1]}/{v[2]}", v[3]) for u, v in c.items()})
    top.set_ylabel("completeness % (mean of seeds)")
    bottom.set_ylabel("validation runs that crash %")
    stalls.set_ylabel("runs at the action limit %")
    stalls.set_xlabel("learner updates (k)")
    for ax in (top, bottom, stalls):
        ax.set_ylim(0, 100)
    top.legend()
    top.set_title("validation flats, known poses")
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)


if __name__ == "__main__":
    main()
