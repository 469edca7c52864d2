"""``compare``'s pictures (matplotlib, Agg): a bar chart with 95 % intervals
and one completeness-vs-distance figure per set."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _errors(values, lows, highs) -> np.ndarray:
    """Asymmetric error bars; zero where there is no interval."""
    v = np.array(values, dtype=float)
    lo = np.array([v_ if x is None else x for v_, x in zip(v, lows, strict=True)], dtype=float)
    hi = np.array([v_ if x is None else x for v_, x in zip(v, highs, strict=True)], dtype=float)
    return np.vstack([v - lo, hi - v])


def _grouped(ax, sets: list[str], labels: list[str], value, title: str, ylabel: str) -> None:
    """One group of bars per set, one bar per policy; ``value(set, label)``
    gives (value, low, high) or None."""
    width = 0.8 / max(len(labels), 1)
    x = np.arange(len(sets))
    for i, label in enumerate(labels):
        got = [value(s, label) for s in sets]
        v = [g[0] if g else np.nan for g in got]
        err = _errors(v, [g[1] if g else None for g in got], [g[2] if g else None for g in got])
        ax.bar(x + (i - (len(labels) - 1) / 2) * width, v, width, yerr=err, capsize=3, label=label)
    ax.set_xticks(x, sets)
    ax.set_title(title)
    ax.set_ylabel(ylabel)


def plot_bars(report: dict, path: Path) -> None:
    """Per set: path to 95 % as a multiple of the reference (geometric mean,
    95 % bootstrap interval) and final completeness (mean, 95 % interval)."""
    plt = _pyplot()
    sets = list(report["sets"])
    labels = [p["label"] for p in report["policies"]]
    ref = report["reference"]

    def ratio(s: str, label: str):
        if label == ref:
            return (1.0, None, None)
        r = report["sets"][s]["ratios"].get(label)
        return None if not r or r["geomean"] is None else (r["geomean"], r["low"], r["high"])

    def completeness(s: str, label: str):
        m = report["sets"][s]["summaries"][label]
        if not m["runs"]:
            return None
        low, high = m.get("completeness_low"), m.get("completeness_high")
        return (
            100 * m["completeness_mean"],
            None if low is None else 100 * low,
            None if high is None else 100 * high,
        )

    fig, axes = plt.subplots(1, 2, figsize=(max(8, 2.2 * len(sets) * 2), 4.2))
    _grouped(axes[0], sets, labels, ratio, f"path to 95 % / {ref}", "ratio (geometric mean)")
    axes[0].axhline(1.0, color="black", lw=0.8, ls="--")
    _grouped(axes[1], sets, labels, completeness, "final completeness", "% of the footprint")
    axes[1].set_ylim(0, 105)
    axes[1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.suptitle("compare: 95 % bootstrap intervals", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_curves(name: str, curve: dict, protocol: dict, path: Path) -> None:
    """Mean completeness against true path length, every policy on one figure."""
    plt = _pyplot()
    grid = curve["grid_m"]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, values in curve.items():
        if label != "grid_m":
            ax.plot(grid, 100 * np.asarray(values), label=label)
    for level in (90, 95, 99):
        ax.axhline(level, color="grey", lw=0.5, ls=":")
    ax.set_xlabel("path length, m (true)")
    ax.set_ylabel("mean completeness, % (a run held at its final value)")
    ax.set_ylim(0, 101)
    ax.set_title(f"{name}: {protocol['poses']} poses, {protocol['starts']} start(s)")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
