"""The figures ``compare`` reports, as pure functions of a run's trace.

A trace is one row per action (and one at the start): the true path length so
far (metres), the map's true completeness (a fraction of the world's
footprint) and the action count. Nothing here runs an episode, so every
figure can be checked on a hand-made trace.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import bootstrap

LEVELS = (0.90, 0.95, 0.99)  # "path / actions to X %"
CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 10_000
# Fewer pairs than this get no interval (and no "real"): a bootstrap of 2 or 3
# values has 3 to 10 distinct resamples, and its percentile interval is the
# spread of the pairs themselves, not a 95 % interval.
MIN_PAIRS = 4


def as_trace(rows) -> np.ndarray:
    """``rows`` of (path m, completeness, actions) as an (n, 3) float array."""
    trace = np.asarray(rows, dtype=np.float64).reshape(-1, 3)
    if len(trace) == 0:
        raise ValueError("a trace needs at least its first row (the start)")
    return trace


def level_name(level: float) -> str:
    """``0.95`` -> ``"95"``: the key a level's figures go under."""
    return f"{round(100 * level):d}"


def distance_to(trace: np.ndarray, level: float) -> dict:
    """Path metres and actions until completeness first reaches ``level``. A
    run that never does counts at its full length and is flagged
    (``reached`` False): it stays in every mean, total and ratio."""
    hit = np.flatnonzero(trace[:, 1] >= level)
    i = int(hit[0]) if len(hit) else len(trace) - 1
    return {"m": float(trace[i, 0]), "actions": int(trace[i, 2]), "reached": bool(len(hit))}


def coverage_auc(trace: np.ndarray, budget_m: float) -> float:
    """(1 / D) x the integral of completeness over path [0, D] (trapezoids
    between rows), completeness held at its final value from the run's end to
    D. D is the longest path of any policy on the same world, start and run,
    so every policy there is scored over the same distance."""
    d, c = trace[:, 0], trace[:, 1]
    if budget_m <= 0:
        return float(c[-1])
    inside = d <= budget_m
    d, c = d[inside], c[inside]
    area = float(np.sum(np.diff(d) * (c[1:] + c[:-1]) / 2))
    area += (budget_m - d[-1]) * c[-1]
    return area / budget_m


def held_completeness(trace: np.ndarray, grid_m: np.ndarray) -> np.ndarray:
    """Completeness at each distance of ``grid_m``: the last row at or before
    it, the final value past the run's end (for curves on a shared axis)."""
    i = np.searchsorted(trace[:, 0], grid_m, side="right") - 1
    return trace[np.clip(i, 0, len(trace) - 1), 1]


def run_figures(trace: np.ndarray) -> dict:
    """The per-run figures that need no other run (AUC needs the budget)."""
    out = {"completeness": float(trace[-1, 1]), "length_m": float(trace[-1, 0])}
    for level in LEVELS:
        reach = distance_to(trace, level)
        name = level_name(level)
        out[f"path_{name}_m"] = reach["m"]
        out[f"actions_{name}"] = reach["actions"]
        out[f"reached_{name}"] = reach["reached"]
    return out


def curve_points(trace: np.ndarray, points: int = 40) -> list[list[float]]:
    """At most ``points`` rows of (path m, completeness), evenly spaced over
    the run and always with its last row: the run's curve, small enough to
    keep beside every run in the report."""
    idx = np.unique(np.linspace(0, len(trace) - 1, min(points, len(trace))).round().astype(int))
    return [[round(float(trace[i, 0]), 3), round(float(trace[i, 1]), 4)] for i in idx]


def mean_interval(values, seed: int = 0) -> dict:
    """The mean with its 95 % percentile bootstrap interval (scipy)."""
    x = np.asarray(values, dtype=np.float64)
    out = {"mean": float(x.mean()) if len(x) else None, "low": None, "high": None, "n": len(x)}
    if len(x) >= 2:
        ci = bootstrap(
            (x,),
            np.mean,
            confidence_level=CONFIDENCE,
            method="percentile",
            n_resamples=BOOTSTRAP_RESAMPLES,
            random_state=seed,
        ).confidence_interval
        out["low"], out["high"] = float(ci.low), float(ci.high)
    return out


def paired_ratio(values, reference, seed: int = 0) -> dict:
    """The geometric mean of the per-pair ratios ``values / reference`` with
    a 95 % bootstrap interval: scipy's percentile bootstrap of the mean log
    ratio, resampling pairs (each pair = one world, start and run for both
    policies), then exponentiated. ``real``: the interval excludes 1. Pairs
    where either side is not a positive length (a run that crashed before
    moving) cannot form a ratio; they are counted in ``excluded``. Under
    :data:`MIN_PAIRS` pairs: the geometric mean alone."""
    a = np.asarray(values, dtype=np.float64)
    b = np.asarray(reference, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paired values need one shape, got {a.shape} and {b.shape}")
    ok = (a > 0) & (b > 0) & np.isfinite(a) & np.isfinite(b)
    logs = np.log(a[ok] / b[ok])
    out = {"geomean": None, "low": None, "high": None, "real": False}
    out.update(pairs=int(ok.sum()), excluded=int((~ok).sum()))
    if len(logs) == 0:
        return out
    out["geomean"] = float(np.exp(logs.mean()))
    if len(logs) >= MIN_PAIRS:
        ci = mean_interval(logs, seed)
        out["low"], out["high"] = float(np.exp(ci["low"])), float(np.exp(ci["high"]))
        out["real"] = bool(out["low"] > 1 or out["high"] < 1)
    return out


def summarise(runs: list[dict]) -> dict:
    """One policy on one set: means, shares and totals over its runs."""
    n = len(runs)
    out = {"runs": n}
    if n == 0:
        return out
    out["completeness_mean"] = float(np.mean([r["completeness"] for r in runs]))
    out["length_mean"] = float(np.mean([r["length_m"] for r in runs]))
    out["actions_mean"] = float(np.mean([r["actions"] for r in runs]))
    for level in LEVELS:
        name = level_name(level)
        path = [r[f"path_{name}_m"] for r in runs]
        out[f"reached_{name}_share"] = sum(r[f"reached_{name}"] for r in runs) / n
        out[f"not_reached_{name}"] = sum(not r[f"reached_{name}"] for r in runs)
        out[f"path_{name}_mean"] = float(np.mean(path))
        out[f"path_{name}_total"] = float(np.sum(path))
        out[f"actions_{name}_mean"] = float(np.mean([r[f"actions_{name}"] for r in runs]))
    if all("auc" in r for r in runs):
        out["auc_mean"] = float(np.mean([r["auc"] for r in runs]))
    out["crashes"] = sum(r["crashed"] for r in runs)
    out["explored_stops"] = sum(r.get("explored", False) for r in runs)
    out["decision_ms_mean"] = float(np.mean([r["decision_ms"] for r in runs]))
    return out
