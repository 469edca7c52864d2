"""What does each reward pay for a route? Frontier exploration and policy
files driven on the same validation flats (known poses, evaluate's 99 % goal,
start 0 and evaluate's seed, no explored stop: the runs of the target
figures), with the paper's four rewards (Eq. 9-13, default values) computed
on every step of every route, whichever reward the policy was trained on.

Why: no curiosity policy has come near frontier's path (1.2 x),
while the oracle reward's has. If the curiosity reward pays frontier's short
route less than the longer routes the curiosity policies drive, the excess is
what that reward asks for, not a failure to learn it, and no amount of
training on it would shorten the path.

    python experiments/route_returns.py results/policies/curiosity_general.pt \\
        oracle=results/policies/oracle_general.pt --out /tmp/rr

Per route: metres, actions, completeness, crash, and per reward the
undiscounted sum and the return discounted by the learner's gamma (0.99).
Writes ``<out>/route_returns.json`` and ``route_returns.png``. Validation
flats only: it refuses test worlds like ``validate`` does.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig  # noqa: E402
from curiosity_mapper.actors.rewards import REWARDS, RewardConfig, make_reward  # noqa: E402
from curiosity_mapper.common.catalog import expand_worlds  # noqa: E402
from curiosity_mapper.common.errors import ConfigError  # noqa: E402
from curiosity_mapper.evaluate import (  # noqa: E402
    EVAL_GOAL,
    eval_config_for,
    make_policy,
    run_episode,
)
from curiosity_mapper.learner.config import DDPGConfig  # noqa: E402
from curiosity_mapper.validate import check_validation_only  # noqa: E402


class RewardTap:
    """The env's reward, returned unchanged, with what each of the four
    rewards pays for the same step recorded beside it (fresh objects, so the
    curiosity buffer of the tap is not the env's)."""

    def __init__(self, inner, cfg: RewardConfig) -> None:
        self.inner = inner
        self.rewards = {name: make_reward(name, cfg) for name in REWARDS}
        self.paid: dict[str, list[float]] = {name: [] for name in REWARDS}

    def reset(self, ctx, rng) -> None:
        self.inner.reset(ctx, rng)
        for i, r in enumerate(self.rewards.values()):
            r.reset(ctx, np.random.default_rng(i))
        for v in self.paid.values():
            v.clear()

    def __call__(self, ctx) -> float:
        for name, r in self.rewards.items():
            self.paid[name].append(float(r(ctx)))
        return self.inner(ctx)


def discounted(rewards: list[float], gamma: float) -> float:
    """sum_t gamma^t r_t: the value of the route from its start."""
    return float(np.sum(np.asarray(rewards) * gamma ** np.arange(len(rewards))))


def drive(cfg: EnvConfig, spec: str, world: str, gamma: float) -> dict:
    """One run from start 0 with every reward tapped."""
    env = ApartmentExploreEnv(replace(cfg, pose_source="truth", explored_stop=0), world=world)
    tap = env.reward_fn = RewardTap(env.reward_fn, env.cfg.rewards)
    run = run_episode(env, make_policy(spec, env, 0), start=0, seed=0)  # evaluate's episode
    out = {
        "length_m": run["length_m"],
        "actions": run["actions"],
        "completeness": run["completeness"],
        "crashed": run["crashed"],
        # the curiosity reward pays at novel positions only (Eq. 10)
        "novel_positions": int(sum(p > 0 for p in tap.paid["curiosity"][: env.actions])),
        "sum": {k: round(float(np.sum(v)), 3) for k, v in tap.paid.items()},
        "return": {k: round(discounted(v, gamma), 3) for k, v in tap.paid.items()},
    }
    env.close()
    return out


def summary(rows: list[dict], names: list[str]) -> dict:
    """Means per explorer, and per policy how many flats its route earned more
    than frontier's under each reward."""
    out = {}
    for n in names:
        runs = [r[n] for r in rows]
        s = {
            "length_m_mean": round(float(np.mean([r["length_m"] for r in runs])), 3),
            "completeness_mean": round(float(np.mean([r["completeness"] for r in runs])), 4),
            "crashes": sum(r["crashed"] for r in runs),
            "novel_positions_mean": round(float(np.mean([r["novel_positions"] for r in runs])), 2),
            "return_mean": {
                k: round(float(np.mean([r["return"][k] for r in runs])), 3) for k in REWARDS
            },
            "sum_mean": {k: round(float(np.mean([r["sum"][k] for r in runs])), 3) for k in REWARDS},
        }
        if n != "frontier":
            s["return_above_frontier"] = {
                k: sum(r[n]["return"][k] > r["frontier"]["return"][k] for r in rows)
                for k in REWARDS
            }
        out[n] = s
    return out


def against_frontier(rows: list[dict], name: str, reward: str) -> tuple[np.ndarray, np.ndarray]:
    """Per flat: ``name``'s route length over frontier's, and its return under
    ``reward`` beyond frontier route's."""
    ratio = np.array([r[name]["length_m"] / max(r["frontier"]["length_m"], 1e-9) for r in rows])
    diff = np.array([r[name]["return"][reward] - r["frontier"]["return"][reward] for r in rows])
    return ratio, diff


def length_sensitivity(rows: list[dict], names: list[str]) -> dict:
    """Per reward, over every (flat, policy) pair: how the route's return
    beyond frontier's goes with its length over frontier's (the correlation,
    and the least-squares slope per 1 x of frontier's length). A reward that
    asks for the short way pays less as the route grows: a negative slope."""
    out = {}
    policies = [n for n in names if n != "frontier"]
    for k in REWARDS:
        pairs = [against_frontier(rows, n, k) for n in policies]
        ratio = np.concatenate([p[0] for p in pairs])
        diff = np.concatenate([p[1] for p in pairs])
        ok = len(diff) > 2 and diff.std() > 0 and ratio.std() > 0
        slope = float(np.polyfit(ratio, diff, 1)[0]) if ok else None
        base = float(np.mean([r["frontier"]["return"][k] for r in rows]))
        out[k] = {
            "correlation": round(float(np.corrcoef(ratio, diff)[0, 1]), 3) if ok else None,
            "slope_per_x": None if slope is None else round(slope, 3),
            # the slope as a share of frontier route's mean return
            "slope_share": None if slope is None or base == 0 else round(slope / abs(base), 3),
        }
    return out


def draw(doc: dict, path: Path) -> None:
    names = list(doc["summary"])
    rewards = list(REWARDS)
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2))
    width = 0.8 / len(names)
    for i, n in enumerate(names):
        vals = [doc["summary"][n]["return_mean"][k] for k in rewards]
        a.bar(np.arange(len(rewards)) + i * width, vals, width, label=n)
    a.set_xticks(np.arange(len(rewards)) + width * (len(names) - 1) / 2, rewards)
    a.set_ylabel(f"mean return of the route (gamma {doc['gamma']:g})")
    a.set_title(f"{len(doc['rows'])} validation flats, known poses")
    a.axhline(0, color="grey", lw=0.8)
    a.legend(fontsize=8)
    for n in names:
        if n == "frontier":
            continue
        ratio, y = against_frontier(doc["rows"], n, "curiosity")
        b.scatter(ratio, y, s=20, label=n)
    b.axhline(0, color="grey", lw=0.8)
    b.axvline(1.2, color="grey", lw=0.8, ls="--")
    b.set_xlabel("route length / frontier's on the same flat")
    b.set_ylabel("curiosity return - frontier route's")
    b.set_title("does the curiosity reward pay the longer route more?")
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def finish(doc: dict) -> dict:
    """The summaries of a document's rows (also for rows read back)."""
    names = [k for k in doc["rows"][0] if k != "world"]
    doc["summary"] = summary(doc["rows"], names)
    doc["length_sensitivity"] = length_sensitivity(doc["rows"], names)
    return doc


def route_returns(policies: list[str], world: str, log=print) -> dict:
    worlds = expand_worlds(world)
    check_validation_only(worlds)
    gamma = DDPGConfig().gamma
    cfgs = {"frontier": (EnvConfig(completeness_goal=EVAL_GOAL), "frontier")}
    for item in policies:
        name, _, p = item.rpartition("=")
        name = name or Path(p).stem
        if name in cfgs:
            raise ConfigError(f"two explorers are named {name}; name them (NAME=FILE)")
        cfgs[name] = (eval_config_for(p)[0], p)
    rows = []
    for w in worlds:
        row = {"world": w}
        for name, (cfg, spec) in cfgs.items():
            row[name] = drive(cfg, spec, w, gamma)
        rows.append(row)
        log(
            f"[route_returns] {w}: "
            + " | ".join(
                f"{n} {row[n]['length_m']:.1f} m {100 * row[n]['completeness']:.1f} %"
                f"{' crash' if row[n]['crashed'] else ''} curiosity "
                f"{row[n]['return']['curiosity']:.1f} oracle {row[n]['return']['oracle']:.1f}"
                for n in cfgs
            )
        )
    doc = {
        "world": world,
        "gamma": gamma,
        "policies": policies,
        "rewards": RewardConfig().__dict__,
        "rows": rows,
    }
    return finish(doc)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "policies", nargs="*", help="policy files, or NAME=FILE (frontier is always driven)"
    )
    ap.add_argument(
        "--rows", help="an earlier route_returns.json: summarise and draw its rows again"
    )
    ap.add_argument("--world", default="flat:validation:30", help="validation flats only")
    ap.add_argument("--out", default=".", help="folder for the JSON and the picture")
    args = ap.parse_args()
    try:
        if args.rows:
            doc = finish(json.loads(Path(args.rows).read_text()))
        elif args.policies:
            doc = route_returns(args.policies, args.world)
        else:
            raise ConfigError("name one or more policy files, or --rows FILE")
    except (ConfigError, OSError, ValueError, KeyError, IndexError) as e:
        sys.exit(f"route_returns: {e}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "route_returns.json").write_text(json.dumps(doc, indent=1) + "\n")
    draw(doc, out / "route_returns.png")
    for n, s in doc["summary"].items():
        ret = ", ".join(f"{k} {v:.1f}" for k, v in s["return_mean"].items())
        above = s.get("return_above_frontier")
        print(
            f"{n}: {s['length_m_mean']:.1f} m, {100 * s['completeness_mean']:.1f} %, "
            f"{s['crashes']} crashes, {s['novel_positions_mean']:.1f} novel positions; "
            f"returns {ret}" + (f"; above frontier's on {above} flats" if above else "")
        )
    for k, v in doc["length_sensitivity"].items():
        print(f"{k}: return beyond frontier's against route length: {v}")
    print(f"-> {out / 'route_returns.json'} / .png")


if __name__ == "__main__":
    main()
