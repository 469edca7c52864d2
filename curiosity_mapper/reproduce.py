"""``curiosity-mapper reproduce``: the paper's protocol in one resumable command.

1. Train each reward variant on env1 (``train --local --config paper``:
   SLAM service, learner, two actors over Zenoh) with fixed and/or random starts, for
   ``--episodes`` each, under ``OUT/runs/<reward>_<start>``. A run that has its
   episodes already is skipped; one that stopped part-way is resumed
   (``--resume``) for the episodes it still lacks.
2. Export each run's actor as a policy file ``OUT/policies/<reward>_<start>.pt``.
3. Evaluate every policy, frontier exploration and (optionally) a random
   policy on the test worlds (K starts x R runs, RBPF in the loop); each
   evaluation is cached as ``OUT/eval/<label>.json``.
4. Optionally, generalisation over N procedural apartments (curiosity vs
   frontier).
5. Write ``OUT/RESULTS.md``: the budgets, Table 1, the Figure 4 curves
   (``figure4_<start>.png``), compute per decision and the procedural table,
   over everything on record under OUT (runs outside this invocation keep
   their rows while their cached evaluations are valid).
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError, RunFailed
from curiosity_mapper.common.runs import episodes_done, read_episodes

REWARDS = ("curiosity", "sparse", "oracle", "infogain")
STARTS = ("fixed", "random")
BASELINES = ("frontier", "random")


@dataclass
class Plan:
    """What ``reproduce`` trains, evaluates and tabulates."""

    out: Path = param(Path("results"), "folder: runs/, eval/, policies/, RESULTS.md")
    episodes: int = param(400, "training episodes per variant")
    variants: list[str] = param(list(REWARDS), "rewards to train", sep=",")
    start_modes: list[str] = param(list(STARTS), "training start modes", sep=",")
    eval_worlds: list[str] = param(["env2", "env3"], "test worlds", sep=",")
    eval_starts: int = param(4, "test starts per world")
    eval_runs: int = param(3, "test runs per start")
    eval_max_actions: int = param(500, "actions per test run")
    baselines: list[str] = param(["frontier"], "baselines to evaluate (frontier, random)", sep=",")
    procedural: int = param(0, "procedural apartments for the generalisation study (0: skip)")
    train_set: list[str] = param(
        [], "an override for every training run, as train --set takes it", metavar="KEY=VALUE"
    )
    no_train: bool = param(False, "train nothing: evaluate and tabulate the runs under OUT/runs")

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        bad = [v for v in self.variants if v not in REWARDS]
        if bad:
            raise ConfigError(f"unknown variants {bad} (from {', '.join(REWARDS)})")
        bad = [s for s in self.start_modes if s not in STARTS]
        if bad:
            raise ConfigError(f"unknown start modes {bad} (fixed, random)")
        bad = [b for b in self.baselines if b not in BASELINES]
        if bad:
            raise ConfigError(f"unknown baselines {bad} (from {', '.join(BASELINES)})")
        if self.episodes < 1 or self.eval_starts < 1 or self.eval_runs < 1 or self.procedural < 0:
            raise ConfigError("--episodes, --eval-starts, --eval-runs must be >= 1")


def train_variant(plan: Plan, reward: str, start: str, log) -> Path:
    """Train one variant up to ``plan.episodes``. The episodes done are those
    its newest checkpoint learned from (the learner moves any logged after
    it to episodes.lost.csv on --resume); a run with no checkpoint starts
    afresh (``train --local`` sets the old folder aside)."""
    from curiosity_mapper.learner.checkpoint import checkpoint_episodes

    run_dir = plan.out / "runs" / f"{reward}_{start}"
    learned = checkpoint_episodes(run_dir) if (run_dir / "checkpoints").is_dir() else None
    done = learned or 0
    if done >= plan.episodes:
        log(f"[reproduce] {reward}/{start}: {done} episodes already, skipped")
        return run_dir
    resume = ["--resume"] if learned is not None else []
    left = plan.episodes - done
    # Fewer episodes left than the configuration's actors: one actor each (a
    # budget is shared, and train refuses a share of none).
    from curiosity_mapper.run_config import resolve

    fewer = ["--actors", str(left)] if left < resolve("paper", plan.train_set).run.actors else []
    log(
        f"[reproduce] {reward}/{start}: training {left} episodes"
        f"{' (resumed)' if resume else ''} -> {run_dir}"
    )
    cmd = cli_argv(
        "train",
        "--local",
        "--config",
        "paper",
        "--reward",
        reward,
        "--start",
        start,
        "--episodes",
        str(left),
        *fewer,
        "--out",
        str(run_dir),
        "--json",
        *resume,
        *[f"--set={item}" for item in plan.train_set],
    )
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=sys.stderr, text=True)
    if proc.returncode != 0:
        raise RunFailed(f"training {reward}/{start} failed (logs in {run_dir}/logs)")
    return run_dir


def load_latest_path(run_dir: Path) -> Path | None:
    from curiosity_mapper.learner.checkpoint import latest_checkpoint

    return latest_checkpoint(run_dir) if (run_dir / "checkpoints").is_dir() else None


def export_policy(run_dir: Path, path: Path, reward: str, start: str) -> Path:
    from curiosity_mapper.common.policy import load_policy, save_policy
    from curiosity_mapper.learner.checkpoint import load_latest

    found = load_latest(run_dir)
    if found is None:
        raise RunFailed(f"no checkpoint under {run_dir}")
    _, ckpt = found
    actor, meta = load_policy(ckpt)
    rows = read_episodes(run_dir)
    meta = {
        **meta,
        "trained": {
            "world": "env1",
            "start": start,
            "reward": reward,
            "episodes": len(rows),
            "policy_version": meta.get("policy_version"),
            "checkpoint": Path(ckpt).name,
            "last20_completeness_mean": round(
                float(np.mean([r["completeness"] for r in rows[-20:]])), 4
            ),
        },
    }
    return save_policy(path, actor, meta)


def cached_evaluation(
    plan: Plan,
    spec: str,
    label: str,
    worlds: list[str] | None = None,
    starts: int | None = None,
    runs: int | None = None,
) -> dict | None:
    """``OUT/eval/<label>.json`` if it is still valid for ``spec`` under this
    protocol, else None. Left-out ``worlds``/``starts``/``runs`` are taken from
    the cached file itself (a study this invocation does not run, such as
    the procedural one, is still valid if its policy did not change)."""
    path = plan.out / "eval" / f"{label}.json"
    if not path.is_file():
        return None
    cached = json.loads(path.read_text())
    try:
        _, c_worlds, c_starts, c_runs, _ = json.loads(cached.get("cache_key", "null"))
    except (TypeError, ValueError):
        return None
    key = _cache_key(
        spec,
        c_worlds if worlds is None else worlds,
        c_starts if starts is None else starts,
        c_runs if runs is None else runs,
        plan.eval_max_actions,
    )
    return cached if cached.get("cache_key") == key else None


def evaluate_cached(
    plan: Plan, spec: str, label: str, worlds: list[str], starts: int, runs: int, log
) -> dict:
    from curiosity_mapper.evaluate import evaluate

    path = plan.out / "eval" / f"{label}.json"
    cached = cached_evaluation(plan, spec, label, worlds, starts, runs)
    if cached is not None:
        log(f"[reproduce] evaluation of {label}: cached ({path})")
        return cached
    if path.is_file():
        log(f"[reproduce] evaluation of {label}: the policy or protocol changed, evaluating again")
    from curiosity_mapper.actors.env import EnvConfig
    from curiosity_mapper.evaluate import EVAL_GOAL

    env_cfg = EnvConfig(max_actions=plan.eval_max_actions, completeness_goal=EVAL_GOAL)
    doc = evaluate(spec, worlds, starts, runs, plan.out / "eval" / label, env_cfg, log=log)
    doc["cache_key"] = _cache_key(spec, worlds, starts, runs, plan.eval_max_actions)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1))
    return doc


def _cache_key(spec: str, worlds: list[str], starts: int, runs: int, max_actions: int) -> str:
    """What an evaluation depends on: the policy (its weights, or the
    baseline's settings and, for frontier, its code) and the protocol."""
    import hashlib
    from dataclasses import asdict

    from curiosity_mapper.actors.planners import ALIASES, PLANNERS, planner_config, planner_digest

    if Path(spec).is_file():  # the weights, not the file (a re-export rewrites the file)
        from curiosity_mapper.common.policy import load_policy

        actor, _ = load_policy(spec)
        digest = hashlib.sha256()
        for name, tensor in sorted(actor.state_dict().items()):
            digest.update(name.encode())
            digest.update(tensor.numpy().tobytes())
        policy = digest.hexdigest()[:16]
    elif spec in PLANNERS or spec in ALIASES:  # its settings and its code
        policy = json.dumps([asdict(planner_config(spec)), planner_digest(spec)], sort_keys=True)
    else:
        policy = spec
    return json.dumps([policy, worlds, starts, runs, max_actions])


def figure4(plan: Plan, start: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from curiosity_mapper.learner.metrics import moving_average

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), dpi=100)
    for reward in REWARDS:
        run_dir = plan.out / "runs" / f"{reward}_{start}"
        if not (run_dir / "episodes.csv").is_file():
            continue
        rows = read_episodes(run_dir)
        x = np.arange(1, len(rows) + 1)
        axes[0].plot(
            x, moving_average(100 * np.array([r["completeness"] for r in rows]), 20), label=reward
        )
        axes[1].plot(
            x, moving_average(np.array([r["actions"] for r in rows], float), 20), label=reward
        )
    axes[0].axhline(93, color="#d62728", ls="--", lw=1)
    for ax, label in (
        (axes[0], "map completeness [%] (mean of 20)"),
        (axes[1], "actions per episode (mean of 20)"),
    ):
        ax.set_xlabel("training episode")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Figure 4 ({start} start, env1): our runs")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def procedural_study(plan: Plan, policy: Path | None, log) -> dict:
    """Curiosity vs frontier on N procedurally generated apartments (start 0,
    one run); with ``--procedural 0``, the study already on record if it is
    still valid for today's policies."""
    worlds = [f"procedural:{seed}" for seed in range(plan.procedural)]
    if policy is None:
        log("[reproduce] procedural study: no curiosity/fixed policy under OUT/runs, frontier only")
    out = {}
    for label, spec in (("curiosity", str(policy) if policy else None), ("frontier", "frontier")):
        if spec is None:
            continue
        if plan.procedural:
            out[label] = evaluate_cached(plan, spec, f"procedural_{label}", worlds, 1, 1, log)
        elif (doc := cached_evaluation(plan, spec, f"procedural_{label}")) is not None:
            out[label] = doc
    return out


def trained(plan: Plan, reward: str, start: str) -> Path | None:
    """The run directory of a variant that has episodes and a checkpoint."""
    run_dir = plan.out / "runs" / f"{reward}_{start}"
    if episodes_done(run_dir) == 0 or load_latest_path(run_dir) is None:
        return None
    return run_dir


def reproduce(plan: Plan, log=print) -> dict:
    """Train and evaluate what the plan names; tabulate everything under OUT.

    RESULTS.md always covers every trained run under ``OUT/runs`` and every
    baseline and study on record: a run outside this invocation's variants
    or start modes keeps its row while its cached evaluation is still valid
    (same weights, same protocol), and is named as not evaluated otherwise,
    so a partial invocation never drops earlier results from the page."""
    from curiosity_mapper.evaluate import markdown_table

    plan.out.mkdir(parents=True, exist_ok=True)
    planned = {(r, s) for s in plan.start_modes for r in plan.variants}
    if not plan.no_train:
        for start in plan.start_modes:
            for reward in plan.variants:
                train_variant(plan, reward, start, log)
    policies, results, stale = {}, {}, []
    protocol = (plan.eval_worlds, plan.eval_starts, plan.eval_runs)
    for start in STARTS:
        for reward in REWARDS:
            run_dir = trained(plan, reward, start)
            if run_dir is None:
                if (reward, start) in planned:
                    log(f"[reproduce] {reward}/{start}: not trained, left out (--no-train)")
                continue
            label = f"{reward}_{start}"
            path = export_policy(run_dir, plan.out / "policies" / f"{label}.pt", reward, start)
            policies[label] = path
            if (reward, start) in planned:
                results[label] = evaluate_cached(plan, str(path), label, *protocol, log)
            elif (doc := cached_evaluation(plan, str(path), label, *protocol)) is not None:
                results[label] = doc
            else:
                stale.append(label)
                log(
                    f"[reproduce] {label}: no valid evaluation under this protocol, not in "
                    f"the table (name it in --variants/--start-modes to evaluate it)"
                )
    for baseline in dict.fromkeys([*plan.baselines, *BASELINES]):
        if baseline in plan.baselines:
            results[baseline] = evaluate_cached(plan, baseline, baseline, *protocol, log)
        elif (doc := cached_evaluation(plan, baseline, baseline, *protocol)) is not None:
            results[baseline] = doc
    starts_on_record = [s for s in STARTS if any(trained(plan, r, s) for r in REWARDS)]
    figures = {s: figure4(plan, s, plan.out / f"figure4_{s}.png") for s in starts_on_record}
    procedural = procedural_study(plan, policies.get("curiosity_fixed"), log)
    write_results(plan, results, figures, procedural, markdown_table, stale)
    return {
        "results": str(plan.out / "RESULTS.md"),
        "policies": {k: str(v) for k, v in policies.items()},
        "table": {k: v["per_world"] for k, v in results.items()},
    }


def exploration(run_dir: Path) -> str:
    """How the actors explored over a run's launches (``launches.jsonl``): the
    noise kind, its anneal and the training guide, when they were on.
    Runs launched before that record existed: parameter noise if the actors
    logged its scale with their episodes, OU otherwise (the only other kind
    there was)."""
    path = run_dir / "launches.jsonl"
    if not path.is_file():
        logs = [p.read_text(errors="replace") for p in (run_dir / "logs").glob("actor*.log")]
        if any("param_sigma" in text for text in logs):
            return "param (from the actor logs)"
        return "ou (no launch record)"
    kinds = []
    for line in path.read_text().splitlines():
        actor = json.loads(line)["actor_config"]
        noise, guide = actor["noise"], actor.get("guide", {})  # older records: no guide
        kind = noise["kind"]
        if noise.get("decay_until_version"):
            kind += f" annealed to {noise['final_scale']:g} by v{noise['decay_until_version']}"
        if guide.get("kind", "none") != "none":
            until = f" to v{guide['until_version']}" if "until_version" in guide else ""
            kind += f" + {guide['kind']} guide{until}"
        if kind not in kinds:
            kinds.append(kind)
    return ", then ".join(kinds)


def write_results(
    plan: Plan, results: dict, figures: dict, procedural: dict, table_fn, stale: list[str] = ()
) -> str:
    lines = ["# Results: the paper's comparison, measured by us", ""]
    lines += ["Written by `curiosity-mapper reproduce`. Budgets used:", ""]
    lines += [
        "| run | episodes trained | last-20 completeness (training) | exploration |",
        "| --- | --- | --- | --- |",
    ]
    planned = {(r, s) for s in plan.start_modes for r in plan.variants}
    for start in STARTS:
        for reward in REWARDS:
            run_dir = plan.out / "runs" / f"{reward}_{start}"
            if not (run_dir / "episodes.csv").is_file():
                if (reward, start) in planned:
                    lines.append(f"| {reward} / {start} start | not trained | - | - |")
                continue
            rows = read_episodes(run_dir)
            last = np.mean([r["completeness"] for r in rows[-20:]]) if rows else float("nan")
            short = "" if len(rows) >= 400 else " (shorter than the paper's 400)"
            lines.append(
                f"| {reward} / {start} start | {len(rows)}{short} | {100 * last:.1f} % "
                f"| {exploration(run_dir)} |"
            )
    lines += [
        "",
        f"Test: {', '.join(plan.eval_worlds)}, {plan.eval_starts} starts x "
        f"{plan.eval_runs} runs each, RBPF in the loop; a run ends at 99 % completeness of "
        f"the SLAM map, a crash, {plan.eval_max_actions} actions, or (frontier) when no "
        "frontier is left. Completeness is the SLAM map's against the world's floor, in %; "
        "length is the true trajectory, in m; ms / decision is the policy's compute per "
        "action.",
        "",
    ]
    if stale:
        lines += [
            f"Not in the table (trained, but no evaluation under this protocol for "
            f"these weights): {', '.join(stale)}.",
            "",
        ]
    lines.append(table_fn(results))
    for start, path in figures.items():
        lines += [f"![Figure 4, {start} start]({path.name})", ""]
    if procedural:
        lines += ["## Generalisation: procedural apartments", ""]
        lines.append(table_fn({k: _pooled(v) for k, v in procedural.items()}))
    general = plan.out / "general" / "README.md"  # the general explorers' runs, curated by hand
    if general.is_file():
        lines += ["", "## Generalisation: training across apartments", ""]
        lines.append(general.read_text().replace("](run", "](general/run"))
    text = "\n".join(lines) + "\n"
    (plan.out / "RESULTS.md").write_text(text)
    return text


def _pooled(doc: dict) -> dict:
    """A multi-world evaluation as one world 'procedural' (the table's row)."""
    from curiosity_mapper.evaluate import _stats

    runs = [{**r, "world": "procedural"} for r in doc["runs"]]
    return {**doc, "runs": runs, "per_world": {"procedural": _stats(runs)}}
