"""Why did a run stall? One evaluation episode of a policy file on a
validation flat (known poses, evaluate's 99 % goal and seed), traced action by
action: the true pose, the path cost to the nearest frontier (the frontier
field's, metres), the field's downhill direction relative to the heading, the
action, the nearest reading and the completeness. Writes a CSV and a picture
of the path cost and completeness over the episode.

    python experiments/trace_episode.py results/policies/curiosity_general.pt flat:143 --out /tmp/t

A stall shows as a saw-tooth: the cost falls to a minimum where the way to the
frontier turns off (a door), the policy drives past it and the cost climbs
again. Validation flats only: it refuses test worlds like ``validate`` does.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from curiosity_mapper.actors.env import ApartmentExploreEnv  # noqa: E402
from curiosity_mapper.common.errors import ConfigError  # noqa: E402
from curiosity_mapper.evaluate import eval_config_for, make_policy  # noqa: E402
from curiosity_mapper.validate import check_validation_only  # noqa: E402

COLUMNS = (
    "action", "x", "y", "theta_deg", "cost_m", "downhill_deg", "downhill_slope",
    "v", "w", "min_range", "completeness", "reward",
)  # fmt: skip


def trace(
    policy_file: str, world: str, start: int = 0, max_actions: int | None = None
) -> tuple[list[dict], float]:
    """The episode's rows (``COLUMNS``), one per action, and its final completeness."""
    check_validation_only([world])
    cfg, spec = eval_config_for(policy_file)
    if not spec.frontier_field:
        raise ConfigError(f"{policy_file}: its observation has no frontier field to trace")
    if max_actions is not None:
        cfg = replace(cfg, max_actions=max_actions)
    env = ApartmentExploreEnv(cfg, world=world)
    env.frontiers.want_cost = True  # the cost is read, not paid: the reward is unchanged
    policy = make_policy(policy_file, env, 0)
    obs, info = env.reset(seed=0, options={"start": start})
    policy.reset()
    g, field_at = spec.frontier_field, spec.slices()["frontier_field"]
    rows, done, reward = [], False, 0.0
    while not done:
        action = np.asarray(policy(obs), dtype=np.float32)
        field = obs[field_at]
        k = int(np.argmin(field))
        pose = env.sim.pose
        rows.append(
            {
                "action": len(rows),
                "x": round(float(pose[0]), 3),
                "y": round(float(pose[1]), 3),
                "theta_deg": round(math.degrees(float(pose[2])), 1),
                "cost_m": round(env.frontiers.cost, 3) if math.isfinite(env.frontiers.cost) else "",
                "downhill_deg": round(360.0 * k / g, 1),
                "downhill_slope": round(float(field[k]), 3),
                "v": round(float(action[0]), 3),
                "w": round(float(action[1]), 3),
                "min_range": round(float(env.sim.ranges.min()), 3),
                "completeness": round(float(info["completeness"]), 4),
                "reward": round(reward, 3),
            }
        )
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    final = env.map_completeness()
    env.close()
    return rows, final


def draw(rows: list[dict], title: str, path: Path) -> None:
    t = [r["action"] for r in rows]
    cost = [r["cost_m"] if r["cost_m"] != "" else np.nan for r in rows]
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, cost, color="tab:red", lw=1.2, label="path cost to the nearest frontier")
    ax.set_xlabel("action")
    ax.set_ylabel("path cost [m]")
    ax2 = ax.twinx()
    ax2.plot(
        t, [100 * r["completeness"] for r in rows], color="tab:blue", lw=1.2, label="completeness"
    )
    ax2.set_ylabel("completeness [%]", color="tab:blue")
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], loc="upper left", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("policy")
    ap.add_argument("world", help="a validation flat, e.g. flat:143")
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--out", default=".", help="folder for <name>.csv and <name>.png")
    ap.add_argument(
        "--max-actions",
        type=int,
        default=None,
        help="shorter episodes (the observation's actions-left fraction changes with it)",
    )
    args = ap.parse_args()
    try:
        rows, final = trace(args.policy, args.world, args.start, args.max_actions)
    except ConfigError as e:
        sys.exit(f"trace_episode: {e}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    name = f"trace_{Path(args.policy).stem}_{args.world.replace(':', '')}_start{args.start}"
    with open(out / f"{name}.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    draw(rows, f"{Path(args.policy).stem} on {args.world}, start {args.start}", out / f"{name}.png")
    print(f"{len(rows)} actions, completeness {100 * final:.1f} %, {out / name}.csv / .png")


if __name__ == "__main__":
    main()
