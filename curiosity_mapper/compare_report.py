"""``compare``'s report: the figures from the cached traces, then one JSON
file, a Markdown table and the plots.

Everything that needs more than one run is computed here, at report time: the
distance budget of the area under the curve (the longest path of any policy
on the same world, start and run), the paired ratios and their intervals, the
best classical planner of a set and the multiples of the reference tour.
"""

from __future__ import annotations

import json
import re
from dataclasses import asdict
from pathlib import Path

import numpy as np

from curiosity_mapper.common.runs import code_version
from curiosity_mapper.compare_metrics import (
    as_trace,
    coverage_auc,
    curve_points,
    held_completeness,
    mean_interval,
    paired_ratio,
    run_figures,
    summarise,
)

CURVE_POINTS = 100  # the shared distance grid of a set's mean curves


def _rows(policies, jobs, results) -> dict:
    """Per-run figures by (policy label, world spec, start, run)."""
    rows = {}
    for job in jobs:
        result = results[job["key"]]
        if job["kind"] != "run" or "error" in result:
            continue
        trace = as_trace(result["trace"])
        episode = result["episode"]
        row = {
            "policy": job["policy"]["label"],
            "world": job["world"]["spec"],
            "start": job["start"],
            "run": job["run"],
            **run_figures(trace),
            "actions": episode["actions"],
            "crashed": episode["crashed"],
            "explored": episode.get("explored", False),
            "decision_ms": episode["decision_total_ms"],
            "policy_ms": episode["decision_ms"],
            "features_ms": episode["features_ms"],
            "_trace": trace,
        }
        rows[(row["policy"], row["world"], row["start"], row["run"])] = row
    return rows


def _add_auc(rows: dict) -> None:
    """Each run's AUC over its (world, start, run)'s budget: the longest path there."""
    budget: dict = {}
    for (_, world, k, r), row in rows.items():
        budget[world, k, r] = max(budget.get((world, k, r), 0.0), row["length_m"])
    for (_, world, k, r), row in rows.items():
        row["budget_m"] = budget[world, k, r]
        row["auc"] = coverage_auc(row["_trace"], row["budget_m"])


def _tours(jobs, results) -> dict:
    """(world spec, start) -> {"oracle_tour": {...}, "lower_bound": {...}}."""
    out = {}
    for job in jobs:
        result = results[job["key"]]
        if job["kind"] == "tour" and "error" not in result:
            out[job["world"]["spec"], job["start"]] = {
                k: result[k] for k in ("oracle_tour", "lower_bound")
            }
    return out


def _paired(
    runs_a: dict, runs_b: dict, field: str = "path_95_m", both_reached: bool = False
) -> dict:
    """The paired ratio of ``field`` over the runs both policies have; with
    ``both_reached``, only the pairs in which both runs reached 95 %."""
    keys = sorted(set(runs_a) & set(runs_b))
    if both_reached:
        keys = [k for k in keys if runs_a[k]["reached_95"] and runs_b[k]["reached_95"]]
    a = [runs_a[k][field] for k in keys]
    b = [runs_b[k][field] for k in keys]
    return paired_ratio(a, b)


def _tour_multiples(runs: dict, tours: dict) -> dict:
    """A policy's path to 95 % as a multiple of the oracle tour and of the lower
    bound of its world and start (geometric mean, 95 % interval)."""
    out = {}
    for kind in ("oracle_tour", "lower_bound"):
        pairs = [
            (row["path_95_m"], tours[row["world"], row["start"]][kind]["length_m"])
            for row in runs.values()
            if (row["world"], row["start"]) in tours
        ]
        if pairs:
            a, b = zip(*pairs, strict=True)
            out[kind] = paired_ratio(a, b)
    return out


def _mean_curve(per_policy: dict) -> dict:
    """Mean completeness on a shared distance grid, each run held at its final
    value past its end."""
    longest = max(
        (row["length_m"] for runs in per_policy.values() for row in runs.values()), default=0
    )
    grid = np.linspace(0.0, max(longest, 1e-6), CURVE_POINTS)
    curve = {"grid_m": [round(float(g), 3) for g in grid]}
    for label, runs in per_policy.items():
        if runs:
            c = np.mean([held_completeness(row["_trace"], grid) for row in runs.values()], axis=0)
            curve[label] = [round(float(v), 4) for v in c]
    return curve


def _best_classical(policies, summaries: dict) -> dict | None:
    """The planner (not random, not a policy file) with the smallest total
    path to 95 % on the set."""
    planners = [p.label for p in policies if p.kind == "planner" and summaries[p.label]["runs"]]
    if not planners:
        return None
    best = min(planners, key=lambda label: summaries[label]["path_95_total"])
    return {"policy": best, "path_95_total": summaries[best]["path_95_total"]}


def _set_report(policies, ref, worlds, rows, tours) -> dict:
    specs = {w.spec for w in worlds}
    per_policy = {
        p.label: {k[1:]: row for k, row in rows.items() if k[0] == p.label and k[1] in specs}
        for p in policies
    }
    summaries = {}
    for label, runs in per_policy.items():
        s = summarise(list(runs.values()))
        if runs:
            ci = mean_interval([row["completeness"] for row in runs.values()])
            s["completeness_low"], s["completeness_high"] = ci["low"], ci["high"]
        summaries[label] = s
    ratios = {
        p.label: _paired(per_policy[p.label], per_policy[ref.label])
        for p in policies
        if p.label != ref.label
    }
    best = _best_classical(policies, summaries)
    vs_best, vs_best_reached = {}, {}
    if best is not None:
        others = [p.label for p in policies if p.label != best["policy"]]
        vs_best = {q: _paired(per_policy[q], per_policy[best["policy"]]) for q in others}
        # A run that never reached 95 % counts at its full length, however
        # short a crash made it; over the pairs where both runs reached it,
        # every ratio is of two paths to 95 %.
        vs_best_reached = {
            q: _paired(per_policy[q], per_policy[best["policy"]], both_reached=True) for q in others
        }
    set_tours = {f"{spec}#{k}": t for (spec, k), t in tours.items() if spec in specs}
    return {
        "worlds": [w.spec for w in worlds],
        "summaries": summaries,
        "ratios": ratios,
        "best_classical": best,
        "vs_best_classical": vs_best,
        "vs_best_classical_both_reached": vs_best_reached,
        "tour_multiples": {
            label: _tour_multiples(runs, tours) for label, runs in per_policy.items()
        },
        "reference_tours": set_tours,
        "curve": _mean_curve(per_policy),
    }


def build_report(policies, ref, sets, jobs, results, protocol, starts, runs, failures) -> dict:
    """The whole report (the JSON file); :func:`summary` is its ``--json`` part."""
    rows = _rows(policies, jobs, results)
    _add_auc(rows)
    tours = _tours(jobs, results)
    report = {
        "protocol": {
            **asdict(protocol),
            "starts": starts,
            "runs_per_start": runs,
            "stopping_rule": protocol.rule(),
        },
        "policies": [asdict(p) for p in policies],
        "code_version": code_version(),
        "reference": ref.label,
        "sets": {
            name: _set_report(policies, ref, worlds, rows, tours) for name, worlds in sets.items()
        },
        "failures": failures,
        "runs": [
            {
                **{k: v for k, v in row.items() if k != "_trace"},
                "curve": curve_points(row["_trace"]),
            }
            for row in rows.values()
        ],
    }
    return report


def summary(report: dict) -> dict:
    """The report without its per-run rows and curves: the ``--json`` line."""
    out = {k: v for k, v in report.items() if k != "runs"}
    out["sets"] = {
        name: {k: v for k, v in s.items() if k != "curve"} for name, s in report["sets"].items()
    }
    return out


def slug(name: str) -> str:
    """A set's name as part of a file name (``flat:test:50`` -> ``flat_test_50``)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("_") or "set"


def write_files(report: dict, out: Path) -> dict:
    """compare.json, compare.md, bars.png and one curves_<set>.png per set."""
    from curiosity_mapper.compare_plots import plot_bars, plot_curves
    from curiosity_mapper.compare_table import markdown

    out.mkdir(parents=True, exist_ok=True)
    files = {"json": out / "compare.json", "markdown": out / "compare.md", "bars": out / "bars.png"}
    files["json"].write_text(json.dumps(report, indent=1))
    files["markdown"].write_text(markdown(report))
    plot_bars(report, files["bars"])
    for name, s in report["sets"].items():
        if len(s["curve"]) > 1:
            path = out / f"curves_{slug(name)}.png"
            plot_curves(name, s["curve"], report["protocol"], path)
            files[f"curves {name}"] = path
    return {k: str(v) for k, v in files.items()}
