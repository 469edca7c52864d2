"""Where does a policy's path go? A policy file and the frontier explorer on
the same validation flats (known poses, evaluate's 99 % goal, start 0 and
evaluate's seed), traced action by action, so that the path of each run
can be split:

- ``final``: what ``evaluate`` reports (metres, completeness, actions);
- ``at_frontier``: the metres the policy had driven when its map first
  reached the completeness frontier exploration ended at on that flat (none
  when it never did): the part of the excess that is the route itself;
- ``stop``: where ``--explored-stop N`` would have ended the run (N actions
  in a row without a reachable frontier in the env's own map): the part that
  is driving on once nothing is left to reach;
- ``left``: what the policy's map has left to reach when its run ends, by the
  env's frontier field (the frontier the observation and the stop read,
  on 0.2 m blocks) and by the frontier explorer's own planner on the same
  map (0.05 m cells, paths kept 0.35 m from walls): ``both`` (a frontier
  both can reach: for a run at the limit, a stall of the policy), ``field``
  (only the field's: a gap the robot cannot pass), ``explorer`` (only the
  explorer's: a frontier the observation does not show) or ``none`` (nothing
  reachable is left, and the 99 % goal is out of reach).

    python experiments/path_budget.py results/policies/curiosity_general.pt --out /tmp/pb

Writes ``<out>/path_budget_<policy>.json`` and a picture (mean completeness
over metres driven for both explorers, and each flat's path against
frontier's). Validation flats only: it refuses test worlds like
``validate`` does.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig  # noqa: E402
from curiosity_mapper.actors.frontier import explorer_for  # noqa: E402
from curiosity_mapper.common.catalog import expand_worlds  # noqa: E402
from curiosity_mapper.common.errors import ConfigError  # noqa: E402
from curiosity_mapper.evaluate import EVAL_GOAL, eval_config_for, make_policy  # noqa: E402
from curiosity_mapper.validate import check_validation_only  # noqa: E402

# An explored-stop this long never fires: the env keeps the frontier cost
# up to date (it is read here), and the episode ends as evaluate's does.
NEVER = 10**9


def trace(cfg: EnvConfig, policy_spec: str, world: str, probe: bool = True) -> dict:
    """One evaluation episode from start 0: per action (metres driven,
    completeness, whether the env's map had a reachable frontier), and with
    ``probe`` what the map has left to reach at its end (:func:`what_is_left`)."""
    env = ApartmentExploreEnv(replace(cfg, pose_source="truth", explored_stop=NEVER), world=world)
    policy = make_policy(policy_spec, env, 0)
    obs, info = env.reset(seed=0, options={"start": 0})
    policy.reset()
    steps, done = [], False
    while not done:
        action = policy(obs)
        if policy.finished:  # the frontier explorer has nothing left
            break
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        steps.append(
            (
                float(info["trajectory_length"]),
                float(info["completeness"]),
                math.isfinite(env.frontiers.cost),
            )
        )
    final = env.map_completeness()
    left = what_is_left(env) if probe else None  # frontier's own runs need no probe
    env.close()
    return {"steps": steps, "completeness": final, "crashed": bool(info["crashed"]), "left": left}


def what_is_left(env: ApartmentExploreEnv) -> str:
    """``both`` / ``field`` / ``explorer`` / ``none``: who can still reach a
    frontier from the robot's pose on the env's map (module docstring)."""
    if env.frontiers is None or not env.frontiers.want_cost:
        raise ConfigError("what_is_left needs an env that keeps the frontier cost (explored_stop)")
    field = math.isfinite(env.frontiers.cost)
    reachable, _ = explorer_for(env).frontiers(env.pose_source.map(), env.sim.pose)
    return {(True, True): "both", (True, False): "field", (False, True): "explorer"}.get(
        (field, bool(reachable)), "none"
    )


def split(policy: dict, frontier: dict, stop: int, max_actions: int) -> dict:
    """One flat's row: the policy's path split against frontier's."""
    steps = policy["steps"]
    f_len = frontier["steps"][-1][0] if frontier["steps"] else 0.0
    f_c = frontier["completeness"]
    at = next((m for m, c, _ in steps if c >= f_c), None)
    run, stop_at = 0, len(steps) - 1
    for i, (_, _, reachable) in enumerate(steps):
        run = 0 if reachable else run + 1
        if run >= stop:
            stop_at = i
            break
    length = steps[-1][0] if steps else 0.0
    return {
        "frontier_m": round(f_len, 3),
        "frontier_completeness": round(f_c, 4),
        "final_m": round(length, 3),
        "final_completeness": round(policy["completeness"], 4),
        "actions": len(steps),
        "crashed": policy["crashed"],
        "at_limit": not policy["crashed"] and len(steps) >= max_actions,
        "at_frontier_m": None if at is None else round(at, 3),
        "stop_m": round(steps[stop_at][0], 3) if steps else 0.0,
        "stop_completeness": round(steps[stop_at][1], 4) if steps else 0.0,
        "stopped": stop_at < len(steps) - 1,
        "left": policy.get("left"),
    }


def summary(rows: list[dict]) -> dict:
    """The ratios are sums of metres over frontier's sums on the same flats.

    ``ended_x_frontier`` is the path of the runs that ended before the action
    limit without a crash, and ``limit_share_of_excess`` the part of all the
    metres beyond frontier's that the runs at the limit drove (the stalls
    against the route).
    """
    f = np.array([r["frontier_m"] for r in rows])
    reached = [r for r in rows if r["at_frontier_m"] is not None]
    ended = [r for r in rows if not r["at_limit"] and not r["crashed"]]
    limit = [r for r in rows if r["at_limit"]]
    excess = sum(r["final_m"] - r["frontier_m"] for r in rows)

    def ratio(key: str, subset: list[dict]) -> float:
        return round(
            sum(r[key] for r in subset) / max(sum(r["frontier_m"] for r in subset), 1e-9), 3
        )

    return {
        "flats": len(rows),
        "frontier_m_mean": round(float(f.mean()), 3),
        "final_m_mean": round(float(np.mean([r["final_m"] for r in rows])), 3),
        "final_x_frontier": ratio("final_m", rows),
        "stop_x_frontier": ratio("stop_m", rows),
        "reached_frontier_completeness": len(reached),
        "at_frontier_x_frontier": ratio("at_frontier_m", reached) if reached else None,
        "final_x_frontier_where_reached": ratio("final_m", reached) if reached else None,
        "ended_x_frontier": ratio("final_m", ended) if ended else None,
        "limit_share_of_excess": (
            round(sum(r["final_m"] - r["frontier_m"] for r in limit) / excess, 3)
            if excess > 0
            else None
        ),
        "crashes": sum(r["crashed"] for r in rows),
        "at_limit": len(limit),
        # None where the rows predate the probe (no "left" to count)
        "at_limit_left": (
            {k: sum(r["left"] == k for r in limit) for k in ("both", "field", "explorer", "none")}
            if all(r.get("left") for r in limit)
            else None
        ),
        "completeness_mean": round(float(np.mean([r["final_completeness"] for r in rows])), 4),
        "frontier_completeness_mean": round(
            float(np.mean([r["frontier_completeness"] for r in rows])), 4
        ),
    }


def budget(policy_file: str, world: str, stop: int = 30, log=print) -> tuple[dict, dict]:
    """Per-flat rows and their summary, plus the traces (for the picture)."""
    if stop < 1:
        raise ConfigError(f"--stop must be >= 1 action, got {stop}")
    worlds = expand_worlds(world)
    check_validation_only(worlds)
    cfg, _ = eval_config_for(policy_file)
    f_cfg = EnvConfig(completeness_goal=EVAL_GOAL)
    rows, traces = [], {}
    for w in worlds:
        p, f = trace(cfg, policy_file, w), trace(f_cfg, "frontier", w, probe=False)
        row = {"world": w, **split(p, f, stop, cfg.max_actions)}
        rows.append(row)
        traces[w] = (p["steps"], f["steps"])
        log(
            f"[path_budget] {w}: frontier {row['frontier_m']:.1f} m "
            f"{100 * row['frontier_completeness']:.1f} % | policy {row['final_m']:.1f} m "
            f"{100 * row['final_completeness']:.1f} %, {row['actions']} actions"
            f"{' (crash)' if row['crashed'] else ''}; at frontier's % "
            f"{'-' if row['at_frontier_m'] is None else format(row['at_frontier_m'], '.1f')} m; "
            f"stop {row['stop_m']:.1f} m"
        )
    doc = {"policy": policy_file, "world": world, "stop": stop, "rows": rows, **summary(rows)}
    return doc, traces


def mean_curve(traces: list[list[tuple]], grid: np.ndarray) -> np.ndarray:
    """Mean completeness over metres driven; a finished run keeps its last value
    (and before its first step, its first)."""
    out = []
    for steps in traces:
        if not steps:
            out.append(np.zeros_like(grid))
            continue
        m = np.array([s[0] for s in steps])
        c = np.array([s[1] for s in steps])
        out.append(np.interp(grid, m, c, left=c[0], right=c[-1]))
    return 100 * np.mean(out, axis=0)


def draw(doc: dict, traces: dict, path: Path) -> None:
    name = doc.get("label") or Path(doc["policy"]).stem
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    longest = max(max(p[-1][0] if p else 0, f[-1][0] if f else 0) for p, f in traces.values())
    grid = np.linspace(0, longest, 200)
    a.plot(grid, mean_curve([f for _, f in traces.values()], grid), label="frontier")
    a.plot(grid, mean_curve([p for p, _ in traces.values()], grid), label=name)
    a.set_xlabel("metres driven")
    a.set_ylabel("mean completeness [%]")
    a.set_title(f"{doc['flats']} validation flats, known poses")
    a.legend(loc="lower right")
    a.grid(alpha=0.3)
    rows = doc["rows"]
    f = np.array([r["frontier_m"] for r in rows])
    for key, label, marker in (
        ("final_m", "final", "o"),
        ("at_frontier_m", "at frontier's %", "x"),
    ):
        pts = [(r["frontier_m"], r[key]) for r in rows if r[key] is not None]
        b.scatter(*zip(*pts, strict=True), marker=marker, s=22, label=label)
    top = max(f.max(), max(r["final_m"] for r in rows)) * 1.05
    b.plot([0, top], [0, top], color="grey", lw=0.8, label="1 x")
    b.plot([0, top], [0, 1.2 * top], color="grey", lw=0.8, ls="--", label="1.2 x")
    b.set_xlim(0, top)
    b.set_ylim(0, top)
    b.set_xlabel("frontier's path [m]")
    b.set_ylabel(f"{name}'s path [m]")
    b.set_title(
        f"final {doc['final_x_frontier']:.2f} x, +stop {doc['stop_x_frontier']:.2f} x frontier's"
    )
    b.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("policy")
    ap.add_argument("--world", default="flat:validation:30", help="validation flats only")
    ap.add_argument("--stop", type=int, default=30, help="explored-stop N to split at, actions")
    ap.add_argument("--out", default=".", help="folder for the JSON and the picture")
    ap.add_argument("--label", help="the policy's name in the files and picture (its file's stem)")
    args = ap.parse_args()
    try:
        doc, traces = budget(args.policy, args.world, args.stop)
        doc["label"] = args.label or Path(args.policy).stem
    except ConfigError as e:
        sys.exit(f"path_budget: {e}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    name = f"path_budget_{doc['label']}"
    (out / f"{name}.json").write_text(json.dumps(doc, indent=1) + "\n")
    draw(doc, traces, out / f"{name}.png")
    print(
        f"{doc['flats']} flats: frontier {doc['frontier_m_mean']:.1f} m, policy "
        f"{doc['final_m_mean']:.1f} m = {doc['final_x_frontier']:.2f} x; where it reached "
        f"frontier's completeness ({doc['reached_frontier_completeness']} flats) "
        f"{doc['at_frontier_x_frontier']} x then, {doc['final_x_frontier_where_reached']} x at "
        f"the end; +stop {doc['stop_x_frontier']:.2f} x; {doc['crashes']} crashes, "
        f"{doc['at_limit']} at the limit (left to reach at the end: {doc['at_limit_left']}), "
        f"their metres {doc['limit_share_of_excess']} of the excess; ended before it "
        f"{doc['ended_x_frontier']} x -> {out / name}.json / .png"
    )


if __name__ == "__main__":
    main()
