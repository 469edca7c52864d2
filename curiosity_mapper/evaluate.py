"""``curiosity-mapper evaluate``: the paper's test protocol.

For each world, K starts x R runs, with the RBPF in the loop (in-process, the
same filter the service runs): the policy acts on the env's observation, the
episode ends as in training (completeness goal on the SLAM estimate, a crash,
or the action budget) or when a frontier explorer has no frontier left; with
``--explored-stop N`` (its own row, ``+stop``) also when the env's frontier map
has had no reachable frontier for N actions, for any policy.
Reported per run: the map's true completeness (the SLAM map aligned with the
world's footprint), trajectory length, actions, crash, and the compute per
decision; then mean +- std per world, a markdown table like the paper's
Table 1, and one picture per run.

Policies: a policy file or training checkpoint (greedy: no exploration
noise), a classical planner (:mod:`actors.planners`: ``nearest``, ``explore-lite``,
``distance-advantage``, ``info-gain``, ``tsp``; ``frontier`` is explore-lite) or ``random``.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from curiosity_mapper.actors.env import (
    ApartmentExploreEnv,
    EnvConfig,
    config_for_spec,
    environment_spec,
)
from curiosity_mapper.actors.explorer import explorer_policy, is_explorer_file
from curiosity_mapper.actors.planners import ALIASES, make_planner, planner_names
from curiosity_mapper.actors.policies import RandomPolicy
from curiosity_mapper.actors.recording import EpisodeRecorder
from curiosity_mapper.actors.safety import CollisionMonitor
from curiosity_mapper.common.catalog import resolve_world
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.policy import greedy_action, load_policy
from curiosity_mapper.common.process import compile_seconds, use_one_thread
from curiosity_mapper.common.spec import EnvironmentSpec
from curiosity_mapper.wiring import make_env

BUILTIN_POLICIES = (*planner_names(), *ALIASES, "random")
# Test runs end when the SLAM map is this complete. Not the training goal
# (0.93): the paper's Table 1 reports up to 99 %, so its test runs went past it.
EVAL_GOAL = 0.99


class _Greedy:
    def __init__(self, path: str) -> None:
        self.actor, self.meta = load_policy(path)
        self.finished = False

    def reset(self) -> None:
        pass

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return greedy_action(self.actor, obs)


class _Random(RandomPolicy):
    finished = False

    def reset(self) -> None:
        pass


def is_actor_file(spec: str) -> bool:
    """A policy file of a trained Actor (steering from its observation), not a
    planner's name nor an explorer file (a learned frontier chooser)."""
    return spec not in BUILTIN_POLICIES and Path(spec).is_file() and not is_explorer_file(spec)


def make_policy(spec: str, env: ApartmentExploreEnv, seed: int):
    if spec in BUILTIN_POLICIES and spec != "random":
        return make_planner(spec, env)
    if spec == "random":
        return _Random(seed)
    if not Path(spec).is_file():
        raise ConfigError(
            f"--policy must be one of {', '.join(BUILTIN_POLICIES)} or a policy file;"
            f" no such file: {spec}"
        )
    # A policy file's net is small: on a busy machine more threads only wait on
    # each other (96 ms a decision on the real maps beside two compares). numba's
    # count too, or an in-process RBPF's first update sets torch's back to two.
    # It holds for the rest of the process: the RBPF of any later run too.
    use_one_thread()
    if is_explorer_file(spec):
        return explorer_policy(spec, env)
    return _Greedy(spec)


def policy_label(spec: str, safety: float = 0.0, explored_stop: int = 0) -> str:
    """The row name: the policy, with ``+safety`` when a collision monitor drives
    and ``+stop`` when runs also end at the env's "nothing left to explore"."""
    label = spec if spec in BUILTIN_POLICIES else Path(spec).stem
    return label + ("+safety" if safety > 0 else "") + ("+stop" if explored_stop > 0 else "")


def run_episode(
    env: ApartmentExploreEnv,
    policy,
    start: int,
    seed: int,
    recorder=None,
    monitor=None,
    trace: list | None = None,
    end_when_finished: bool = True,
) -> dict:
    """One episode; ``recorder`` (an :class:`EpisodeRecorder`) writes it as MCAP;
    ``monitor`` (a :class:`CollisionMonitor`) filters every action; ``trace``
    (a list) gets one ``(true path m, true completeness, actions)`` row at the
    start and after every action; ``end_when_finished=False``: a policy's own
    ``finished`` does not end the episode (it stands still until the env does)."""
    obs, info = env.reset(seed=seed, options={"start": start})
    if trace is not None:
        _trace_row(env, info, trace)
    policy.reset()
    if monitor is not None:
        monitor.reset()
    if recorder is not None:
        recorder.start(env)
    done, think, features = False, [], [env.features_ms]
    compiled = 0.0  # s of the decisions' time that numba spent compiling
    while not done:
        # a decision's time without numba compiling the kernels it first
        # calls (on a fresh clone, seconds: 62 ms a decision instead of 3)
        t0, c0 = time.perf_counter(), compile_seconds()
        action = policy(obs)
        if monitor is not None:
            action = monitor(env.sim.ranges, action)
        compiling = compile_seconds() - c0
        think.append(time.perf_counter() - t0 - compiling)
        compiled += compiling
        if policy.finished and end_when_finished:
            break
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        if trace is not None:
            _trace_row(env, info, trace)
        if not done:  # an observation the policy decides on
            features.append(env.features_ms)
        if recorder is not None:
            recorder.step(env, action, reward, info, getattr(policy, "goal_xy", None))
    if recorder is not None:
        recorder.finish(env)
    completeness = info.get("final_completeness")
    if completeness is None:  # stopped by the policy, not by the env
        completeness = env.map_completeness()
    out = {
        "start": start,
        "completeness": round(float(completeness), 4),
        "length_m": round(float(info["trajectory_length"]), 3),
        "actions": int(info["actions"]),
        "crashed": bool(info["crashed"]),
        "decision_ms": round(1000 * float(np.mean(think)), 3),
        "compile_s": round(compiled, 3),
        "features_ms": round(float(np.mean(features)), 3),
    }
    if monitor is not None:
        out["safety_interventions"] = monitor.interventions
    if env.cfg.explored_stop:
        out["explored"] = bool(info.get("explored", False))
    return out


def _trace_row(env: ApartmentExploreEnv, info: dict, trace: list) -> None:
    """Append where the episode stands. The map changes only on a step whose
    scan was processed, so the true completeness (a map copy, ~2 ms with the
    RBPF) is measured on those steps and carried over on the others."""
    if "final_completeness" in info:
        completeness = info["final_completeness"]
    elif info.get("processed", True) or not trace:
        completeness = env.map_completeness()
    else:
        completeness = trace[-1][1]
    trace.append((float(info["trajectory_length"]), float(completeness), int(info["actions"])))


def eval_config_for(policy_file: str) -> tuple[EnvConfig, EnvironmentSpec]:
    """The evaluation env (the 99 % goal) with the observation ``policy_file``
    was trained on, and that observation's spec (an explorer file's: the env's
    own, it reads the map, not extra observation)."""
    if is_explorer_file(policy_file):
        cfg = EnvConfig(completeness_goal=EVAL_GOAL)
        return cfg, environment_spec(cfg)
    _, meta = load_policy(policy_file)
    spec = EnvironmentSpec.from_meta(meta)
    return config_for_spec(EnvConfig(completeness_goal=EVAL_GOAL), spec), spec


def at_limit(runs: list[dict], max_actions: int) -> int:
    """Runs that neither finished nor crashed before the action limit: the
    stalls: the runs that circle a mapped room while a frontier is left."""
    return sum(1 for r in runs if not r["crashed"] and r["actions"] >= max_actions)


def _stats(runs: list[dict]) -> dict:
    c = np.array([r["completeness"] for r in runs])
    length = np.array([r["length_m"] for r in runs])
    return {
        "completeness_mean": round(float(c.mean()), 4),
        "completeness_std": round(float(c.std()), 4),
        "length_mean": round(float(length.mean()), 3),
        "length_std": round(float(length.std()), 3),
        "crashes": int(sum(r["crashed"] for r in runs)),
        "decision_ms_mean": round(float(np.mean([r["decision_ms"] for r in runs])), 3),
        "features_ms_mean": round(float(np.mean([r.get("features_ms", 0.0) for r in runs])), 3),
    }


def _check_protocol(worlds: list[str], starts: int, runs: int, poses: str, safety: float) -> None:
    """Refuse what no evaluation can run; results and pictures go by a world's
    name, so two worlds may not share one."""
    if poses not in ("rbpf", "truth"):
        raise ConfigError(f"poses must be rbpf or truth, got {poses!r}")
    if safety < 0:
        raise ConfigError(f"--safety must be >= 0 metres (0: off), got {safety:g}")
    if starts < 1 or runs < 1:
        raise ConfigError("--starts and --runs must be >= 1")
    names = [resolve_world(w).name for w in worlds]
    if len(set(names)) < len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ConfigError(
            f"more than one world is named {', '.join(twice)} "
            f"(from {', '.join(worlds)}); give each map its own name"
        )


def _collision_monitor(env, safety: float) -> CollisionMonitor | None:
    """The optional collision monitor for ``env``'s robot (``safety`` 0: none)."""
    if safety <= 0:
        return None
    return CollisionMonitor(env.sim.offsets, env.cfg.sim.robot, env.cfg.sim.lidar.max_range, safety)


def _progress(label: str, result: dict, start: int) -> str:
    """One run's line on the log."""
    features = f" + {result['features_ms']:.2f} ms features" if result["features_ms"] else ""
    if result.get("compile_s", 0.0) >= 0.05:
        features += f" (not counted: {result['compile_s']:.1f} s compiling numba kernels)"
    return (
        f"[evaluate] {label} {result['world']} start {start} run {result['run']}: completeness "
        f"{100 * result['completeness']:.1f} %, {result['length_m']:.1f} m, "
        f"{result['actions']} actions{' (crash)' if result['crashed'] else ''}, "
        f"{result['decision_ms']:.2f} ms/decision{features}"
    )


def _one_run(env, policy, label, k, r, seed, recorder, monitor, out, log) -> dict:
    """Run ``r`` from start ``k``: its result, with its recording and picture."""
    episode = run_episode(env, policy, k, seed + 1000 * k + r, recorder, monitor)
    result = {"world": env.world.name, **episode, "run": r}
    if recorder is not None and recorder.files and not recorder.failed:
        result["recording"] = str(recorder.files[-1])
    if out is not None:
        picture = out / f"{label}_{env.world.name}_start{k}_run{r}.png"
        env.save_png(picture, f"{label} on {env.world.name}, start {k}, run {r}")
        result["picture"] = str(picture)
    log(_progress(label, result, k))
    return result


def _option_counts(runs: list[dict], safety: float, explored_stop: int) -> dict:
    """What the optional rules did over ``runs``, for the rules that were on."""
    out = {}
    if safety > 0:
        out["safety_keep_m"] = safety
        out["safety_interventions"] = int(sum(r["safety_interventions"] for r in runs))
    if explored_stop:
        out["explored_stop"] = explored_stop
        out["explored"] = int(sum(r["explored"] for r in runs))
    return out


def evaluate(
    spec: str,
    worlds: list[str],
    starts: int,
    runs: int,
    out: Path | None,
    env_cfg: EnvConfig | None = None,
    seed: int = 0,
    log=print,
    poses: str = "rbpf",
    record: Path | None = None,
    safety: float = 0.0,
) -> dict:
    """``poses``: ``rbpf`` (the test protocol) or ``truth`` (known poses: the
    cheap validation of model selection); ``record``: a folder for one MCAP
    file per episode; ``safety`` > 0: a collision monitor keeping that many
    metres between the robot's centre and the scan (its own row: the label
    gets ``+safety``)."""
    _check_protocol(worlds, starts, runs, poses, safety)
    base = replace(env_cfg or EnvConfig(completeness_goal=EVAL_GOAL), pose_source=poses)
    # A policy file is loaded once; its env gets the observation the policy was
    # trained on (older files: the paper's Eq. 8).
    greedy = _Greedy(spec) if is_actor_file(spec) else None
    if greedy is not None:
        base = config_for_spec(base, EnvironmentSpec.from_meta(greedy.meta))
    all_runs, per_world = [], {}
    label = policy_label(spec, safety, base.explored_stop)
    recorder = EpisodeRecorder(record, label=label) if record is not None else None
    for world in worlds:
        env = make_env(replace(base, world=world))
        if starts > len(env.world.starts):
            raise ConfigError(f"{world} has {len(env.world.starts)} starts, asked for {starts}")
        for k in range(starts):
            if env.world.open_to_edge(k):
                log(
                    f"[evaluate] warning: {world} start {k}: the floor reachable from it runs "
                    "to the map's edge, so the outside counts as floor to be mapped (close "
                    "the map's outline to measure the inside alone)"
                )
        policy = greedy or make_policy(spec, env, seed)
        monitor = _collision_monitor(env, safety)
        world_runs = [
            _one_run(env, policy, label, k, r, seed, recorder, monitor, out, log)
            for k in range(starts)
            for r in range(runs)
        ]
        env.close()
        per_world[env.world.name] = _stats(world_runs)
        all_runs += world_runs
    doc = {
        "policy": spec,
        "world": ",".join(per_world),
        "runs": all_runs,
        **_stats(all_runs),
        "per_world": per_world,
        "starts": starts,
        "runs_per_start": runs,
        "poses": poses,
        **_option_counts(all_runs, safety, base.explored_stop),
    }
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{label}.json").write_text(json.dumps(doc, indent=1))
        (out / f"{label}.md").write_text(markdown_table({label: doc}))
    return doc


def markdown_table(results: dict[str, dict]) -> str:
    """Table 1's layout: env, approach, completeness %, length m (mean +- std)."""
    lines = [
        "| env | approach | completeness % | length m | crashes | ms / decision |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    worlds = sorted({w for doc in results.values() for w in doc["per_world"]})
    for world in worlds:
        for label, doc in results.items():
            s = doc["per_world"].get(world)
            if s is None:
                continue
            n = sum(1 for r in doc["runs"] if r["world"] == world)
            lines.append(
                f"| {world} | {label} | {100 * s['completeness_mean']:.2f} +- "
                f"{100 * s['completeness_std']:.2f} | {s['length_mean']:.2f} +- "
                f"{s['length_std']:.2f} | {s['crashes']} / {n} | {s['decision_ms_mean']:.2f} |"
            )
    return "\n".join(lines) + "\n"
