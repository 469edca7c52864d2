"""Metrics: TensorBoard scalars and CSV files, and the per-episode curves
(completeness and actions per episode: the paper's Figure 4) as CSV and PNG."""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np

from curiosity_mapper.common.runs import read_episodes

EPISODE_FIELDS = [
    "wall_s",
    "actor",
    "episode",
    "completeness",
    "actions",
    "length_m",
    "return",
    "crashed",
    "policy_version",
    "world",
    "start",
    "env_steps",
    "guided_actions",
]


class Metrics:
    """``charts/...``, ``losses/...`` scalars to TensorBoard and metrics.csv
    (long format: wall_s, updates, name, value; new names may appear any time)."""

    def __init__(self, out: Path, tensorboard: bool = True) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.t0 = time.time()
        self.writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(self.out / "tensorboard"))
        path = self.out / "metrics.csv"
        fresh = not path.is_file() or path.stat().st_size == 0
        self._csv = open(path, "a", newline="")  # noqa: SIM115
        if fresh:
            csv.writer(self._csv).writerow(["wall_s", "updates", "name", "value"])
        self.episodes = EpisodeLog(self.out / "episodes.csv")

    def scalars(self, step: int, values: dict[str, float]) -> None:
        if self.writer is not None:
            for k, v in values.items():
                self.writer.add_scalar(k, v, step)
        wall = round(time.time() - self.t0, 3)
        w = csv.writer(self._csv)
        for name, value in values.items():
            w.writerow([wall, step, name, value])
        self._csv.flush()

    def episode(self, step: int, summary: dict) -> None:
        self.episodes.add({"wall_s": round(time.time() - self.t0, 3), **summary})
        if self.writer is not None:
            n = len(self.episodes)
            self.writer.add_scalar("charts/episode_completeness", summary["completeness"], n)
            self.writer.add_scalar("charts/episode_actions", summary["actions"], n)
            self.writer.add_scalar("charts/episode_return", summary["return"], n)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self._csv.close()
        self.episodes.close()


class EpisodeLog:
    def __init__(self, path: Path) -> None:
        self.path = path
        exists = path.is_file() and path.stat().st_size > 0
        self.rows: list[dict] = read_episodes(path) if exists else []
        fields = EPISODE_FIELDS
        if exists:  # a resumed run appends under the header its file already has
            with open(path, newline="") as fh:
                fields = next(csv.reader(fh))
        self._fh = open(path, "a", newline="")  # noqa: SIM115
        self._w = csv.DictWriter(self._fh, fields, extrasaction="ignore", restval=0)
        if not exists:
            self._w.writeheader()

    def __len__(self) -> int:
        return len(self.rows)

    def truncate(self, n: int, aside: Path) -> int:
        """Keep the first ``n`` episodes; append the others to ``aside`` (same
        header) and return how many moved. The rows move as written."""
        if len(self.rows) <= n:
            return 0
        self._fh.close()
        with open(self.path, newline="") as fh:
            header, *raw = list(csv.reader(fh))
        keep, extra = raw[:n], raw[n:]
        new = not aside.is_file() or aside.stat().st_size == 0
        with open(aside, "a", newline="") as fh:
            w = csv.writer(fh)
            if new:
                w.writerow(header)
            w.writerows(extra)
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        with open(tmp, "w", newline="") as fh:
            csv.writer(fh).writerows([header, *keep])
        tmp.replace(self.path)
        self.rows = self.rows[:n]
        self._fh = open(self.path, "a", newline="")  # noqa: SIM115
        self._w = csv.DictWriter(self._fh, header, extrasaction="ignore", restval=0)
        return len(extra)

    def add(self, row: dict) -> None:
        self.rows.append(row)
        self._w.writerow(row)
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    if len(x) == 0:
        return x
    window = max(1, min(window, len(x)))
    c = np.cumsum(np.insert(np.asarray(x, float), 0, 0.0))
    out = np.empty(len(x))
    for i in range(len(x)):
        lo = max(0, i + 1 - window)
        out[i] = (c[i + 1] - c[lo]) / (i + 1 - lo)
    return out


def plot_curves(rows: list[dict], path: Path, title: str = "", window: int = 20) -> Path:
    """Completeness and actions per episode in arrival order (Figure 4 a/b).
    A Figure of its own, not pyplot's global state: the learner draws it on a
    thread beside its training loop."""
    from matplotlib.figure import Figure

    comp = np.array([r["completeness"] for r in rows])
    acts = np.array([r["actions"] for r in rows])
    guided = np.array([int(r.get("guided_actions") or 0) > 0 for r in rows], bool)
    x = np.arange(1, len(rows) + 1)
    fig = Figure(figsize=(11, 4), dpi=100)
    axes = fig.subplots(1, 2)
    # The paper's training goal: the learner does not know the actors' own
    # (--completeness-goal), so the line says which one it is.
    axes[0].axhline(93, color="#d62728", ls="--", lw=1, label="the paper's goal, 93 %")
    for ax, y, label in (
        (axes[0], 100 * comp, "map completeness [%]"),
        (axes[1], acts, "actions per episode"),
    ):
        ax.plot(x[~guided], y[~guided], ".", color="#9ecae1", ms=4, label="episode")
        if guided.any():
            ax.plot(
                x[guided],
                y[guided],
                "x",
                color="#fd8d3c",
                ms=4,
                label="episode with guided actions",
            )
        ax.plot(x, moving_average(y, window), color="#08519c", lw=2, label=f"mean of {window}")
        ax.set_xlabel("training episode")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path
