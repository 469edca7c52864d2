"""A student that predicts what the rollout teacher measures, not what it chose.

The teacher's choice is the shortest of k noisy rollouts: a label that is
partly luck (``rollout_teacher.py --fresh-noise``). Here a small MLP
regresses the teacher's measured difference instead,

    A(i) = path to 95 % after switching to candidate i  -  after keeping the policy's own

over the pair's features (candidate i's, the own choice's, their difference)
and the set's (count, mean, max). Averaged over many decisions the noise
cancels: the fit estimates the expected difference. The student drives
info-gain's rule and switches to the best of info-gain's next ``k - 1``
candidates where the predicted A is below ``-margin`` metres, holding the
switched-to goal as the teacher did.

    python experiments/advantage_student.py train --data runs/fresh_data --out runs/adv.pt
    python experiments/advantage_student.py evaluate runs/adv.pt --flats 48 --jobs 2
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).parent))

from episodes import drive, paired_geomean  # noqa: E402
from imitate_teacher import load_samples  # noqa: E402
from rollout_teacher import MARK, ForcingScorer, HoldingChooser  # noqa: E402

from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.explorer import info_gain_weights, make_chooser  # noqa: E402
from curiosity_mapper.actors.explorer.region import FEATURE_SCALE  # noqa: E402
from curiosity_mapper.actors.planners import make_planner, planner_config  # noqa: E402
from curiosity_mapper.wiring import make_env  # noqa: E402

CLIP_M = 15.0  # a rollout that gave up (200 m) is no 185 m lesson


def nn_tour(start: np.ndarray, points: np.ndarray) -> float:
    """Straight metres of the greedy nearest-neighbour tour from ``start`` over ``points``."""
    left, at, total = list(range(len(points))), start, 0.0
    while left:
        d = [float(np.hypot(*(points[j] - at))) for j in left]
        k = int(np.argmin(d))
        total += d[k]
        at = points[left.pop(k)]
    return total


def layout(phi: np.ndarray, goals: np.ndarray, pose: np.ndarray, own: int, i: int) -> np.ndarray:
    """How candidate ``i`` lies among the others against the own choice: the
    greedy tour over all candidates that starts with it (path there plus a
    nearest-neighbour tour of the rest) minus the own choice's, its straight
    distance to the own goal, whether it lies the same way from the robot, and
    the gain near each (within 3 m) as a share of all gain."""
    gains = np.exp(phi[:, 0])
    path = phi[:, 1]
    rest_i = np.delete(goals, i, axis=0)
    rest_o = np.delete(goals, own, axis=0)
    tour_i = path[i] + nn_tour(goals[i], rest_i)
    tour_o = path[own] + nn_tour(goals[own], rest_o)
    a, b = goals[i] - pose[:2], goals[own] - pose[:2]
    cos = float(a @ b / max(np.hypot(*a) * np.hypot(*b), 1e-6))
    near_i = np.hypot(*(goals - goals[i]).T) < 3.0
    near_o = np.hypot(*(goals - goals[own]).T) < 3.0
    total = max(float(gains.sum()), 1e-9)
    return np.array(
        [
            (tour_i - tour_o) / 10.0,
            tour_o / 10.0,
            float(np.hypot(*(goals[i] - goals[own]))) / 10.0,
            cos,
            gains[near_i].sum() / total,
            gains[near_o].sum() / total,
        ]
    )


def pair_inputs(phi, own: int, others: list[int], goals=None, pose=None) -> np.ndarray:
    """One row per candidate in ``others``: its features, the own choice's,
    the difference, the set's count, mean and max (all scaled), and with
    ``goals`` and ``pose`` the pair's :func:`layout`."""
    x = phi / FEATURE_SCALE
    ctx = np.concatenate([[np.log(len(phi))], x.mean(0), x.max(0)])
    rows = []
    for i in others:
        row = [x[i], x[own], x[i] - x[own], ctx]
        if goals is not None:
            row.append(layout(phi, goals, pose, own, i))
        rows.append(np.concatenate(row))
    return np.asarray(rows, dtype=np.float32)


class Advantage(nn.Module):
    def __init__(self, inputs: int, hidden: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(inputs, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, 1),
        )

    def forward(self, x):
        return self.net(x).squeeze(-1)


def examples(data, use_layout: bool):
    xs, ys, groups = [], [], []
    for g, row in enumerate(data):
        phi, tried, lengths = row["phi"], row["tried"], row["lengths"]
        if len(tried) < 2:
            continue
        lengths = np.minimum(lengths, lengths[0] + CLIP_M)
        extra = (row["goals"], row["pose"]) if use_layout else ()
        xs.append(pair_inputs(phi, tried[0], tried[1:], *extra))
        ys.extend(np.clip(lengths[1:] - lengths[0], -CLIP_M, CLIP_M))
        groups.extend([g] * (len(tried) - 1))
    return np.concatenate(xs), np.asarray(ys, np.float32), np.asarray(groups)


def train(args) -> None:
    torch.manual_seed(args.seed)
    data = load_samples(args.data)
    x, y, groups = examples(data, args.layout)
    rng = np.random.default_rng(args.seed)
    flats = rng.permutation(groups.max() + 1)
    held = np.isin(groups, flats[: len(flats) // 10])  # a tenth of the decisions held out
    model = Advantage(x.shape[1], args.hidden)
    opt = torch.optim.Adam(model.parameters(), lr=args.lr, weight_decay=1e-4)
    xt, yt = torch.as_tensor(x), torch.as_tensor(y)
    tr = np.flatnonzero(~held)
    for epoch in range(args.epochs):
        for b in np.array_split(rng.permutation(tr), max(len(tr) // 256, 1)):
            loss = nn.functional.huber_loss(model(xt[b]), yt[b], delta=2.0)
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            pred = model(xt).numpy()
        val = held
        base = float(np.mean(np.abs(y[val])))  # predicting 0
        err = float(np.mean(np.abs(pred[val] - y[val])))
        corr = float(np.corrcoef(pred[val], y[val])[0, 1])
        print(
            f"epoch {epoch}: held-out MAE {err:.3f} m (zero {base:.3f}), r {corr:.3f}",
            file=sys.stderr,
        )
    blob = {
        "state": model.state_dict(),
        "inputs": x.shape[1],
        "hidden": args.hidden,
        "layout": args.layout,
    }
    torch.save(blob, args.out)
    print(json.dumps({"out": str(args.out), "pairs": len(y), "decisions": len(data)}))


class StudentScorer(ForcingScorer):
    """Info-gain's rule; switches where the model predicts a shorter path."""

    def __init__(self, weights, model: Advantage, k: int, margin: float, use_layout) -> None:
        super().__init__(weights)
        self.model, self.k, self.margin, self.use_layout = model, k, margin, use_layout
        self.switches = 0
        self.pose = None  # set by StudentChooser before every call

    def __call__(self, phi, goals):
        s = super().__call__(phi, goals)  # the hold, as in the teacher
        own = self.chosen
        raw = self.scores
        others = [int(i) for i in np.argsort(-raw) if int(i) != own][: self.k - 1]
        if others:
            with torch.no_grad():
                extra = (goals, self.pose) if self.use_layout else ()
                x = pair_inputs(phi, own, others, *extra)
                a = self.model(torch.as_tensor(x)).numpy()
            j = int(np.argmin(a))
            if a[j] < -self.margin:
                own = others[j]
                self.held = goals[own]
                self.switches += 1
        self.chosen = own
        out = np.array(raw, dtype=np.float64)
        out[own] = float(np.max(s[np.isfinite(s)], initial=0.0)) + 1e9
        return out


class StudentChooser(HoldingChooser):
    """Tells the scorer the robot's pose before it scores."""

    def costs(self, frontiers, view, pose):
        self.scorer.pose = np.asarray(pose, dtype=np.float64)
        return super().costs(frontiers, view, pose)


def load_model(path) -> tuple[Advantage, bool]:
    blob = torch.load(path, map_location="cpu")
    model = Advantage(blob["inputs"], blob["hidden"])
    model.load_state_dict(blob["state"])
    return model.eval(), bool(blob.get("layout", False))


def evaluate_one(job) -> dict:
    who, world, k, margin, poses, start = job
    torch.set_num_threads(1)
    env = make_env(EnvConfig(world=world, pose_source=poses, completeness_goal=MARK))
    decay = planner_config("info-gain").decay
    if who == "info-gain":
        policy = make_planner("info-gain", env)
    else:
        model, use_layout = load_model(who)
        scorer = StudentScorer(info_gain_weights(decay), model, k, margin, use_layout)
        policy = make_chooser(env, scorer, safety_keep=0.0)  # as the teacher drove
        policy.__class__ = StudentChooser
    t0 = time.perf_counter()
    info, to_mark = drive(env, policy, start, 1000 * start, MARK)
    env.close()
    return {
        "who": "info-gain" if who == "info-gain" else "student",
        "world": world,
        "start": start,
        "to_95_m": float(to_mark if to_mark is not None else info["trajectory_length"]),
        "reached_95": to_mark is not None,
        "crashed": bool(info["crashed"]),
        "switches": getattr(getattr(policy, "scorer", None), "switches", 0),
        "seconds": round(time.perf_counter() - t0, 2),
    }


def evaluate(args) -> None:
    worlds = [f"flat:{args.first + i}" for i in range(args.flats)]
    jobs = [
        (who, w, args.k, args.margin, args.poses, s)
        for who in ("info-gain", str(args.file))
        for w in worlds
        for s in range(args.starts)
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(evaluate_one, jobs))
    key = {(r["world"], r["start"]): r for r in rows if r["who"] == "info-gain"}
    mine = [r for r in rows if r["who"] == "student"]
    reference = [key[(r["world"], r["start"])]["to_95_m"] for r in mine]
    print(
        json.dumps(
            {
                "file": str(args.file),
                "margin": args.margin,
                "runs": len(mine),
                **paired_geomean([r["to_95_m"] for r in mine], reference),
                "info_gain_total_m": round(sum(r["to_95_m"] for r in key.values()), 1),
                "student_total_m": round(sum(r["to_95_m"] for r in mine), 1),
                "student_fails": sum((not r["reached_95"]) or r["crashed"] for r in mine),
                "info_gain_fails": sum((not r["reached_95"]) or r["crashed"] for r in key.values()),
                "switches": int(sum(r["switches"] for r in mine)),
            }
        )
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train")
    t.add_argument("--data", type=Path, default=Path("runs/fresh_data"))
    t.add_argument("--out", type=Path, default=Path("runs/adv.pt"))
    t.add_argument("--hidden", type=int, default=64)
    t.add_argument("--epochs", type=int, default=30)
    t.add_argument("--lr", type=float, default=1e-3)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--layout", action="store_true", help="add the pair's layout features")
    e = sub.add_parser("evaluate")
    e.add_argument("file", type=Path)
    e.add_argument("--flats", type=int, default=48)
    e.add_argument("--first", type=int, default=100, help="the first validation seed")
    e.add_argument("--starts", type=int, default=1)
    e.add_argument("--k", type=int, default=3)
    e.add_argument("--margin", type=float, default=0.0, help="m of predicted gain to switch")
    e.add_argument("--poses", default="truth", choices=["truth", "rbpf"])
    e.add_argument("--jobs", type=int, default=1)
    args = p.parse_args()
    {"train": train, "evaluate": evaluate}[args.cmd](args)


if __name__ == "__main__":
    main()
