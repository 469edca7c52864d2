"""``curiosity-mapper validate``: a validation curve over a run's policy
snapshots, and the one it selects.

A learner started with ``--policy-every N`` keeps an actor-only policy file
every N updates under ``RUN/policies``. This evaluates each of them greedily
on the validation flats (never on env2, env3 or the test flats), known poses
by default (the transfer to the RBPF is measured on the selected one
afterwards), and writes:

- ``RUN/validation.json``: per snapshot, its updates, mean completeness,
  crashes, runs ended by the action limit (``at_limit``) and the per-run
  results (kept: a second call only evaluates the snapshots that are new, so
  it can follow a run in flight);
- ``RUN/validation.png``: completeness and crash rate over updates;
- ``RUN/selected.pt``: a copy of the snapshot with the best score, the mean
  completeness minus ``crash_weight`` x the crash rate.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from curiosity_mapper.common.catalog import expand_worlds, split_of
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.files import atomic_write_text


def check_validation_only(worlds: list[str]) -> None:
    """Model selection must not see the flats the figures are reported on."""
    for w in worlds:
        kind, _, tail = w.partition(":")
        if w in ("env2", "env3") or (
            kind == "flat"
            and tail.isdigit()
            and split_of(int(tail)) in ("test", "final", "reserved")
        ):
            raise ConfigError(
                f"validate: {w} is a test world (env2, env3, or a test, final or reserved "
                "flat); select on flat:validation[:N] only"
            )


def score(entry: dict, crash_weight: float) -> float:
    return entry["completeness_mean"] - crash_weight * entry["crash_rate"]


def _earlier(path: Path, worlds: list[str], starts: int, poses: str, log) -> dict:
    """What an earlier call wrote, when it was made on the same protocol."""
    doc = json.loads(path.read_text()) if path.is_file() else {}
    if doc and (doc.get("worlds"), doc.get("starts"), doc.get("poses")) != (worlds, starts, poses):
        log(f"[validate] {path} was made on other worlds/starts/poses: starting it again")
        doc = {}
    return doc


def _entry(snap: Path, result: dict, limit_runs: int) -> dict:
    """A snapshot's line of the curve, from its evaluation."""
    n = len(result["runs"])
    return {
        "policy": snap.name,
        "updates": int(snap.stem.split("_")[1]),
        "completeness_mean": result["completeness_mean"],
        "completeness_std": result["completeness_std"],
        "crashes": result["crashes"],
        "crash_rate": round(result["crashes"] / n, 4),
        "at_limit": limit_runs,
        "runs": n,
        "per_run": [
            {k: r[k] for k in ("world", "completeness", "crashed", "actions", "length_m")}
            for r in result["runs"]
        ],
    }


def validate(
    run: Path,
    world: str = "flat:validation:20",
    starts: int = 1,
    poses: str = "truth",
    crash_weight: float = 0.5,
    seed: int = 0,
    log=print,
) -> dict:
    from curiosity_mapper.actors.env import EnvConfig
    from curiosity_mapper.evaluate import EVAL_GOAL, at_limit, evaluate

    run = Path(run)
    snapshots = sorted((run / "policies").glob("policy_*.pt"))
    if not snapshots:
        raise ConfigError(
            f"validate: no policy snapshots under {run / 'policies'} "
            "(train with --set learner.policy_every=N)"
        )
    worlds = expand_worlds(world)
    check_validation_only(worlds)
    path = run / "validation.json"
    doc = _earlier(path, worlds, starts, poses, log)
    doc.update({"worlds": worlds, "starts": starts, "poses": poses, "crash_weight": crash_weight})
    entries = {e["policy"]: e for e in doc.get("snapshots", [])}
    env_cfg = EnvConfig(completeness_goal=EVAL_GOAL)
    for i, snap in enumerate(snapshots):
        if snap.name in entries:
            continue
        result = evaluate(
            str(snap), worlds, starts, 1, None, env_cfg, seed, log=lambda _m: None, poses=poses
        )
        e = entries[snap.name] = _entry(snap, result, at_limit(result["runs"], env_cfg.max_actions))
        log(
            f"[validate] {i + 1}/{len(snapshots)} {snap.name}: completeness "
            f"{100 * e['completeness_mean']:.1f} %, {e['crashes']}/{e['runs']} crashes, "
            f"{e['at_limit']} at the action limit"
        )
        doc["snapshots"] = sorted(entries.values(), key=lambda e: e["updates"])
        atomic_write_text(path, json.dumps(doc, indent=1))  # progress survives a stop
    doc["snapshots"] = sorted(entries.values(), key=lambda e: e["updates"])
    best = max(doc["snapshots"], key=lambda e: (score(e, crash_weight), e["updates"]))
    doc["selected"] = best["policy"]
    shutil.copyfile(run / "policies" / best["policy"], run / "selected.pt")
    atomic_write_text(path, json.dumps(doc, indent=1))
    doc["picture"] = str(plot_validation(doc, run / "validation.png"))
    log(
        f"[validate] selected {best['policy']} ({best['updates']} updates): completeness "
        f"{100 * best['completeness_mean']:.1f} %, {best['crashes']}/{best['runs']} crashes"
    )
    return doc


def plot_validation(doc: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    snaps = doc["snapshots"]
    u = [e["updates"] for e in snaps]
    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=100)
    ax.plot(u, [100 * e["completeness_mean"] for e in snaps], "o-", label="completeness %")
    ax.plot(u, [100 * e["crash_rate"] for e in snaps], "s--", color="tab:red", label="crashes %")
    sel = next(e for e in snaps if e["policy"] == doc["selected"])
    ax.axvline(sel["updates"], color="grey", lw=0.8)
    ax.set_xlabel("learner updates")
    ax.set_ylim(0, 100)
    ax.set_title(
        f"validation: {len(doc['worlds'])} flats x {doc['starts']} start(s), {doc['poses']} poses"
    )
    ax.legend(loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
