"""How much shorter than info-gain can a frontier choice be, from the same
candidates? An upper bound for a student that learns to choose.

The rollout teacher (Bertsekas' rollout algorithm over a base policy): at
every replan where info-gain has two or more candidates, each of its top
``--k`` candidates is tried in a copy of the episode (the simulator, the
map, the planner's state: ``copy.deepcopy``) that commits to that candidate
and then runs info-gain to the 95 % mark; the candidate whose copy got there
on the shortest path is taken. It sees the true world through the copies,
so it is a teacher, not a policy to ship. The first candidate tried is the
policy's own, unforced: its copy continues exactly as the episode would, so
with known poses (the copies draw the same noise) the teacher is never
longer than the policy it improves on. If it is not much
shorter, no learned choice among these candidates will be.

Known poses, start 0, validation flats only:

    python experiments/rollout_teacher.py --flats 16 --k 4 --jobs 2
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episodes import drive, paired_geomean  # noqa: E402

from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.explorer import (  # noqa: E402
    Chooser,
    LinearScorer,
    info_gain_weights,
    make_chooser,
)
from curiosity_mapper.actors.planners import make_planner, planner_config  # noqa: E402
from curiosity_mapper.wiring import make_env  # noqa: E402

MARK = 0.95


class ForcingScorer:
    """Info-gain's score; remembers the last scores and candidate goals. A
    forced choice (an index into the last candidates) is held: every later
    replan takes the candidate whose goal lies within ``HOLD_M`` of the
    forced goal, until none does (reached, seen, or blacklisted). An object,
    not a closure: ``copy.deepcopy`` copies it with the planner that holds it
    (a function would be shared)."""

    HOLD_M = 1.0

    def __init__(self, weights) -> None:
        self.base = LinearScorer(weights)
        self.scores = None
        self.goals = None  # the last candidates' goals, metres
        self.forced = None  # an index into the last candidates, set from outside
        self.held = None  # the goal being held, metres

    def __call__(self, phi, goals):
        s = self.base(phi)
        self.phi, self.scores, self.goals = phi, s, goals
        if self.forced is not None:
            self.held, self.forced = goals[self.forced], None
        if self.held is not None:
            d = np.hypot(*(goals - self.held).T)
            if len(d) and d.min() < self.HOLD_M:
                k = int(np.argmin(d))
                self.held = goals[k]
                s = np.where(np.arange(len(s)) == k, np.inf, s)
            else:
                self.held = None
        self.chosen = int(np.argmax(s))  # what the policy drives to after this replan
        return s


class HoldingChooser(Chooser):
    """Gives the scorer the candidates' goals beside their features (a
    method, so that a deep copy of the planner calls its own scorer)."""

    def costs(self, frontiers, view, pose):
        phi = self.features(frontiers, view, pose)
        goals = np.array([view.cell_xy(f.goal) for f in frontiers])
        return list(-np.asarray(self.scorer(phi, goals), dtype=np.float64))


def holding_chooser(env, decay: float) -> HoldingChooser:
    policy = make_chooser(env, ForcingScorer(info_gain_weights(decay)))
    policy.__class__ = HoldingChooser  # same state, the costs above
    return policy


def finish(env, policy, obs, info, limit_m: float) -> float:
    """Run ``policy`` on ``env`` to the 95 % mark: the total path (inf past ``limit_m``)."""
    done = info["completeness"] >= MARK
    while not done:
        action = policy(obs)
        if policy.finished:
            return math.inf
        obs, _, terminated, truncated, info = env.step(action)
        if info["crashed"] or info["trajectory_length"] > limit_m:
            return math.inf
        done = terminated or truncated or info["completeness"] >= MARK
    return float(info["trajectory_length"]) if info["completeness"] >= MARK else math.inf


def episode(
    world: str, k: int, decay: float, samples: list | None = None, fresh_noise: bool = False
) -> dict:
    """One teacher episode (``k`` = 1: the policy alone). ``samples`` (a list)
    gets one entry per decision tried: the candidates' features, the indices
    tried (the policy's own choice first), their paths to 95 % and the label
    (the index driven to)."""
    env = make_env(EnvConfig(world=world, pose_source="truth", completeness_goal=MARK))
    policy = holding_chooser(env, decay)
    done, decisions, changed = False, 0, 0
    if k == 1:  # info-gain itself: nothing to try
        info, _ = drive(env, policy, mark=MARK)
        done = True
    else:
        obs, info = env.reset(seed=0, options={"start": 0})
        policy.reset()
    while not done:
        snap = copy.deepcopy((env, policy, obs, info))
        policy.scorer.scores = None
        replans = policy.replans
        action = policy(obs)
        scores = policy.scorer.scores
        if policy.replans > replans and scores is not None and len(scores) > 1:
            own = policy.scorer.chosen
            others = [int(i) for i in np.argsort(-scores) if int(i) != own]
            tried = [own, *others[: k - 1]]
            lengths = []
            for rank, i in enumerate(tried):
                env_c, policy_c, obs_c, info_c = copy.deepcopy(snap)
                if fresh_noise:  # the copy cannot replay the episode's own noise
                    env_c.sim.rng = np.random.default_rng([decisions, rank, 7])
                if rank > 0:  # the first is the policy's own choice: no forcing, no hold
                    policy_c.scorer.forced = i
                lengths.append(finish(env_c, policy_c, obs_c, info_c, limit_m=200.0))
            best = tried[int(np.argmin(lengths))]
            decisions += 1
            label = own
            if best != own and min(lengths) < lengths[0]:
                changed += 1
                label = best
                env, policy, obs, info = copy.deepcopy(snap)
                policy.scorer.forced = best
                action = policy(obs)
            if samples is not None:
                samples.append(
                    {
                        "phi": np.asarray(policy.scorer.phi),
                        "goals": np.asarray(policy.scorer.goals),  # metres
                        "pose": np.array(obs[policy.beams : policy.beams + 3], np.float64),
                        "tried": tried,
                        "lengths": lengths,
                        "label": label,
                    }
                )
        if policy.finished:
            break
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    env.close()
    return {
        "world": world,
        "to_95_m": round(float(info["trajectory_length"]), 3),
        "reached_95": bool(info["completeness"] >= MARK),
        "crashed": bool(info["crashed"]),
        "decisions": decisions,
        "changed": changed,
    }


def planner_episode(world: str, name: str) -> dict:
    """One run of a frozen classical planner to the 95 % mark, as a teacher row."""
    env = make_env(EnvConfig(world=world, pose_source="truth", completeness_goal=MARK))
    info, _ = drive(env, make_planner(name, env), mark=MARK)
    env.close()
    return {
        "world": world,
        "to_95_m": round(float(info["trajectory_length"]), 3),
        "reached_95": bool(info["completeness"] >= MARK),
        "crashed": bool(info["crashed"]),
        "decisions": 0,
        "changed": 0,
    }


def run(job):
    kind, world, k, decay, fresh = job
    t0 = time.time()
    if kind == "nearest":
        row = planner_episode(world, "nearest")
    else:
        k = k if kind == "teacher" else 1  # 1: info-gain itself
        row = episode(world, k, decay, fresh_noise=fresh)
    return {"kind": kind, **row, "seconds": round(time.time() - t0, 1)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--flats", type=int, default=16)
    p.add_argument("--first", type=int, default=100, help="the first validation seed")
    p.add_argument("--k", type=int, default=4)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument(
        "--fresh-noise",
        action="store_true",
        help="each copy draws its own sensor and motion noise: a choice is judged on "
        "a future it cannot replay, which separates structure from luck",
    )
    p.add_argument(
        "--nearest",
        action="store_true",
        help="also run the frozen nearest-frontier planner and give the teacher's "
        "paired ratio to it (the best classical planner on the flats)",
    )
    args = p.parse_args()
    decay = planner_config("info-gain").decay
    worlds = [f"flat:{args.first + i}" for i in range(args.flats)]
    jobs = [
        (kind, w, args.k, decay, args.fresh_noise)
        for w in worlds
        for kind in ("info-gain", "teacher", *(["nearest"] if args.nearest else []))
    ]
    rows = []
    with ProcessPoolExecutor(args.jobs) as pool:
        for row in pool.map(run, jobs):
            rows.append(row)
            print(row, file=sys.stderr)
    base = {r["world"]: r for r in rows if r["kind"] == "info-gain"}
    teach = {r["world"]: r for r in rows if r["kind"] == "teacher"}
    ratios = [teach[w]["to_95_m"] / base[w]["to_95_m"] for w in worlds]
    paired = {
        "vs_info_gain": paired_geomean(
            [teach[w]["to_95_m"] for w in worlds], [base[w]["to_95_m"] for w in worlds]
        )
    }
    if args.nearest:
        near = {r["world"]: r for r in rows if r["kind"] == "nearest"}
        for name, rows_of in (("teacher_vs_nearest", teach), ("info_gain_vs_nearest", base)):
            paired[name] = paired_geomean(
                [rows_of[w]["to_95_m"] for w in worlds], [near[w]["to_95_m"] for w in worlds]
            )
    print(
        json.dumps(
            {
                "paired": paired,
                "decay": decay,
                "k": args.k,
                "fresh_noise": args.fresh_noise,
                "info_gain_total_m": round(sum(base[w]["to_95_m"] for w in worlds), 1),
                "teacher_total_m": round(sum(teach[w]["to_95_m"] for w in worlds), 1),
                "ratio_geomean": round(float(np.exp(np.mean(np.log(ratios)))), 4),
                "runs": rows,
            }
        )
    )


if __name__ == "__main__":
    main()
