"""Can a scorer that sees only the map learn the rollout teacher's choices?

``collect``: the rollout teacher (``rollout_teacher.py``) on training flats
(seeds from 1000 on), every decision it tried saved as (candidate features,
the candidates tried, their paths to 95 %, the one driven to), one ``.npz``
per flat. ``train``: a :class:`set_scorer.SetScorer`
(info-gain's rule plus a learned residual) fitted by cross-entropy to the
teacher's label among the candidates it tried, written as an explorer file.
``evaluate``: that file against info-gain on validation flats, known poses,
path to 95 %.

    python experiments/imitate_teacher.py collect --flats 40 --jobs 2 --data runs/teacher_data
    python experiments/imitate_teacher.py train --data runs/teacher_data --out runs/student.pt
    python experiments/imitate_teacher.py evaluate runs/student.pt --flats 32 --jobs 2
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

sys.path.insert(0, str(Path(__file__).parent))

from episodes import drive  # noqa: E402
from rollout_teacher import MARK, episode  # noqa: E402
from set_scorer import SetScorer, load_scorer, save_scorer  # noqa: E402

from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.explorer import make_chooser  # noqa: E402
from curiosity_mapper.actors.planners import make_planner, planner_config  # noqa: E402
from curiosity_mapper.common.catalog import split_of  # noqa: E402
from curiosity_mapper.wiring import make_env  # noqa: E402


def collect_one(job) -> dict:
    world, k, decay, out, fresh = job
    samples: list = []
    t0 = time.time()
    row = episode(world, k, decay, samples, fresh_noise=fresh)
    np.savez_compressed(
        out / f"{world.replace(':', '_')}.npz",
        phi=np.array([s["phi"] for s in samples], dtype=object),
        goals=np.array([s["goals"] for s in samples], dtype=object),
        pose=np.array([s["pose"] for s in samples]),
        tried=np.array([s["tried"] for s in samples], dtype=object),
        lengths=np.array([s["lengths"] for s in samples], dtype=object),
        label=np.array([s["label"] for s in samples]),
    )
    return {**row, "samples": len(samples), "seconds": round(time.time() - t0, 1)}


def collect(args) -> None:
    args.data.mkdir(parents=True, exist_ok=True)
    decay = planner_config("info-gain").decay
    worlds = [f"flat:{args.first + i}" for i in range(args.flats)]
    if any(split_of(int(w.split(":")[1])) != "train" for w in worlds):
        raise SystemExit("collect on training flats only (seeds from 1000 on)")
    todo = [w for w in worlds if not (args.data / f"{w.replace(':', '_')}.npz").exists()]
    with ProcessPoolExecutor(args.jobs) as pool:
        jobs = [(w, args.k, decay, args.data, args.fresh_noise) for w in todo]
        for row in pool.map(collect_one, jobs):
            print(row, file=sys.stderr)


def load_samples(folder: Path) -> list[dict]:
    """Every decision of the teacher's files (``collect``'s format): phi,
    tried, label, lengths (inf: gave up, read as 200 m) and, where the file
    has them, the candidates' goals and the robot's pose. Each array is read
    from its file once (an npz file decompresses an array at every access)."""
    out = []
    for path in sorted(folder.glob("*.npz")):
        with np.load(path, allow_pickle=True) as d:
            arrays = {name: d[name] for name in d.files}
        for k in range(len(arrays["label"])):
            row = {
                "phi": np.asarray(arrays["phi"][k], dtype=np.float64),
                "tried": [int(t) for t in arrays["tried"][k]],
                "label": int(arrays["label"][k]),
                "lengths": np.minimum(np.asarray(arrays["lengths"][k], dtype=np.float64), 200.0),
            }
            if "goals" in arrays:
                row["goals"] = np.asarray(arrays["goals"][k], dtype=np.float64)
                row["pose"] = np.asarray(arrays["pose"][k], dtype=np.float64)
            out.append(row)
    return out


def load_data(folder: Path) -> list[tuple[np.ndarray, list[int], int, np.ndarray]]:
    """:func:`load_samples` as (phi, tried, label, lengths) tuples."""
    return [(r["phi"], r["tried"], r["label"], r["lengths"]) for r in load_samples(folder)]


def train(args) -> None:
    torch.manual_seed(args.seed)
    data = load_data(args.data)
    changed = sum(label != tried[0] for _, tried, label, _ in data)
    print(f"{len(data)} decisions, {changed} where the teacher changed the choice", file=sys.stderr)
    scorer = SetScorer(hidden=args.hidden)
    opt = torch.optim.Adam(scorer.parameters(), lr=args.lr, weight_decay=1e-4)
    sets = []
    for phi, tried, label, lengths in data:
        if args.soft > 0:  # the teacher's paths: a shorter one more likely, by how much
            target = torch.softmax(torch.as_tensor(-(lengths - lengths.min()) / args.soft), 0)
        else:  # its choice alone
            target = torch.nn.functional.one_hot(torch.tensor(tried.index(label)), len(tried))
        weight = 3.0 if label != tried[0] else 1.0  # the rare changed choices weigh more
        sets.append(
            (
                torch.as_tensor(phi, dtype=torch.float32),
                torch.as_tensor(tried),
                target.float(),
                weight,
            )
        )
    for epoch in range(args.epochs):
        order = np.random.default_rng(epoch).permutation(len(sets))
        total = 0.0
        for i in order:
            phi, tried, target, weight = sets[i]
            logits = scorer(phi)[tried]
            loss = weight * torch.nn.functional.cross_entropy(logits[None], target[None])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss)
        print(f"epoch {epoch}: loss {total / len(sets):.4f}", file=sys.stderr)
    save_scorer(
        args.out,
        scorer,
        {
            "trained": {
                "decisions": len(data),
                "changed": changed,
                "epochs": args.epochs,
                "soft": args.soft,
            }
        },
    )
    print(json.dumps({"out": str(args.out), "decisions": len(data), "changed": changed}))


def evaluate_one(job) -> dict:
    who, world = job
    env = make_env(EnvConfig(world=world, pose_source="truth", completeness_goal=MARK))
    if who == "info-gain":
        policy = make_planner(who, env)
    else:  # a student: the chooser (info-gain's frontier settings) with its scorer
        policy = make_chooser(env, load_scorer(who).rank)
    info, _ = drive(env, policy, mark=MARK)
    env.close()
    return {
        "who": who,
        "world": world,
        "to_95_m": float(info["trajectory_length"]),
        "reached_95": bool(info["completeness"] >= MARK),
        "crashed": bool(info["crashed"]),
    }


def evaluate(args) -> None:
    worlds = [f"flat:{100 + i}" for i in range(args.flats)]
    jobs = [(who, w) for who in ("info-gain", str(args.file)) for w in worlds]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(evaluate_one, jobs))
    base = {r["world"]: r for r in rows if r["who"] == "info-gain"}
    mine = {r["world"]: r for r in rows if r["who"] != "info-gain"}
    ratios = [mine[w]["to_95_m"] / base[w]["to_95_m"] for w in worlds]
    print(
        json.dumps(
            {
                "file": str(args.file),
                "flats": args.flats,
                "info_gain_total_m": round(sum(base[w]["to_95_m"] for w in worlds), 1),
                "student_total_m": round(sum(mine[w]["to_95_m"] for w in worlds), 1),
                "ratio_geomean": round(float(np.exp(np.mean(np.log(ratios)))), 4),
                "student_fails": sum(
                    (not mine[w]["reached_95"]) or mine[w]["crashed"] for w in worlds
                ),
            }
        )
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect")
    c.add_argument("--flats", type=int, default=40)
    c.add_argument("--first", type=int, default=5000, help="the first training seed")
    c.add_argument("--k", type=int, default=3)
    c.add_argument("--jobs", type=int, default=1)
    c.add_argument("--data", type=Path, default=Path("runs/teacher_data"))
    c.add_argument(
        "--fresh-noise",
        action="store_true",
        help="the teacher's copies draw their own noise (labels without replayed luck)",
    )
    t = sub.add_parser("train")
    t.add_argument("--data", type=Path, default=Path("runs/teacher_data"))
    t.add_argument("--out", type=Path, default=Path("runs/student.pt"))
    t.add_argument("--hidden", type=int, default=64)
    t.add_argument("--epochs", type=int, default=10)
    t.add_argument("--lr", type=float, default=1e-3)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument(
        "--soft",
        type=float,
        default=0.0,
        metavar="M",
        help="soft targets: softmax of -(path - shortest) / M over the tried candidates",
    )
    e = sub.add_parser("evaluate")
    e.add_argument("file", type=Path)
    e.add_argument("--flats", type=int, default=32)
    e.add_argument("--jobs", type=int, default=1)
    args = p.parse_args()
    {"collect": collect, "train": train, "evaluate": evaluate}[args.cmd](args)


if __name__ == "__main__":
    main()
