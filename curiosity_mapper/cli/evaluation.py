"""``evaluate`` (the paper's test protocol), ``probe`` (critic vs return), ``demo``."""

from __future__ import annotations

import json
from pathlib import Path

from curiosity_mapper.cli.base import add_run_grid, emit, log
from curiosity_mapper.common.catalog import expand_worlds
from curiosity_mapper.common.config import add_arguments, from_namespace
from curiosity_mapper.common.errors import ConfigError


def add_commands(commands) -> None:
    commands.add("demo", "run one episode with a hand-written policy and save a picture", _add_demo)
    commands.add(
        "evaluate", "the paper's test protocol: K starts x R runs per world", _add_evaluate
    )
    commands.add(
        "validate",
        "a validation curve over a run's policy snapshots (--policy-every), the best selected",
        _add_validate,
    )
    commands.add("probe", "a checkpoint's critic Q against the return it predicts", _add_probe)


def _add_demo(p) -> None:
    from curiosity_mapper.actors.env import EnvConfig

    p.add_argument("--policy", choices=["wander", "random"], default="wander")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="folder for the picture")
    p.add_argument(
        "--record", type=Path, default=None, metavar="FILE", help="the episode as an MCAP file"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    add_arguments(p, EnvConfig)
    p.set_defaults(handler=_run_demo)


def _run_demo(args) -> None:
    from curiosity_mapper.actors.demo import run_demo
    from curiosity_mapper.actors.env import EnvConfig

    cfg = from_namespace(EnvConfig, args)
    emit(run_demo(cfg, args.policy, args.seed, args.out, args.record), args.json)


def _add_evaluate(p) -> None:
    p.add_argument(
        "--policy",
        required=True,
        help="a policy file / checkpoint, a planner (nearest, explore-lite, distance-advantage,"
        " info-gain, tsp; frontier = explore-lite) or random",
    )
    p.add_argument(
        "--world",
        default="env2,env3",
        help="comma-separated worlds; flat:validation[:N] / flat:test[:N] expand to N flats",
    )
    add_run_grid(p, runs=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-actions", type=int, default=500, help="(default: %(default)s)")
    p.add_argument(
        "--completeness-goal",
        type=float,
        default=0.99,  # actors.evaluate.EVAL_GOAL
        help="a run ends when the SLAM map reaches this (training: 0.93)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs/evaluate"),
        help="pictures, <policy>.json and <policy>.md",
    )
    p.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="DIR",
        help="one MCAP file per episode (scan, tf, map, particles, ...; open in Foxglove)",
    )
    p.add_argument(
        "--safety",
        type=float,
        default=0.0,
        metavar="M",
        help="a collision monitor between policy and robot: slow down so that the next "
        "action's arc keeps M metres from every scan point (0: off, the policy alone; its "
        "rows are labelled <policy>+safety)",
    )
    p.add_argument(
        "--explored-stop",
        type=int,
        default=0,
        metavar="N",
        help="also end a run once the env's frontier map (at the pose estimate) has had no "
        "reachable frontier for N actions in a row, whatever the policy (0: off, the test "
        "protocol; its rows are labelled <policy>+stop)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.set_defaults(handler=_run_evaluate)


def _run_evaluate(args) -> None:
    from curiosity_mapper.actors.env import EnvConfig
    from curiosity_mapper.evaluate import evaluate, markdown_table, policy_label

    worlds = expand_worlds(args.world)
    if not worlds:
        raise ConfigError("--world needs at least one world")
    if not 0 < args.completeness_goal <= 1 or args.max_actions < 1:
        raise ConfigError("--completeness-goal must be in (0, 1], --max-actions >= 1")
    if args.explored_stop < 0:
        raise ConfigError(f"--explored-stop must be >= 0 actions, got {args.explored_stop}")
    env_cfg = EnvConfig(
        max_actions=args.max_actions,
        completeness_goal=args.completeness_goal,
        explored_stop=args.explored_stop,
    )
    doc = evaluate(
        args.policy,
        worlds,
        args.starts,
        args.runs,
        args.out,
        env_cfg,
        args.seed,
        log=log,
        poses=args.poses,
        record=args.record,
        safety=args.safety,
    )
    if args.json:
        print(json.dumps(doc), flush=True)
    else:
        label = policy_label(args.policy, args.safety, args.explored_stop)
        print(markdown_table({label: doc}), end="")


def _add_validate(p) -> None:
    p.add_argument("--run", type=Path, required=True, help="the training run folder")
    p.add_argument(
        "--world", default="flat:validation:20", help="validation worlds (never the test ones)"
    )
    p.add_argument("--starts", type=int, default=1, help="the first K starts of each world")
    p.add_argument("--poses", default="truth", choices=["rbpf", "truth"])
    p.add_argument(
        "--crash-weight",
        type=float,
        default=0.5,
        help="score = mean completeness - this x crash rate",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.set_defaults(handler=_run_validate)


def _run_validate(args) -> None:
    from curiosity_mapper.validate import validate

    if args.starts < 1 or args.crash_weight < 0:
        raise ConfigError("validate: --starts must be >= 1 and --crash-weight >= 0")
    doc = validate(args.run, args.world, args.starts, args.poses, args.crash_weight, log=log)
    summary = {k: doc[k] for k in ("selected", "worlds", "starts", "poses", "picture")}
    summary["snapshots"] = len(doc["snapshots"])
    summary["best"] = next(e for e in doc["snapshots"] if e["policy"] == doc["selected"])
    emit(summary, args.json)


def _add_probe(p) -> None:
    p.add_argument("--checkpoint", required=True, help="a training checkpoint (ckpt_*.pt)")
    p.add_argument("--world", default="env1")
    p.add_argument("--start", type=int, default=0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.set_defaults(handler=_run_probe)


def _run_probe(args) -> None:
    from curiosity_mapper.probe import probe

    if not Path(args.checkpoint).is_file():
        raise ConfigError(f"no such checkpoint: {args.checkpoint}")
    doc = probe(args.checkpoint, args.world, args.start, args.seed)
    if args.json:
        print(json.dumps(doc), flush=True)
        return
    print(
        f"{doc['checkpoint']} on {doc['world']} start {doc['start']}: completeness "
        f"{100 * doc['completeness']:.1f} %, {doc['actions']} actions; Q at the start "
        f"{doc['q_start']:.2f} vs return {doc['return_start']:.2f}; mean Q over the "
        f"{doc['actions_with_no_return_left']} actions with no return left: "
        f"{doc['q_mean_where_no_return_left']}"
    )
    for row in doc["steps"]:
        print(f"  t {row['t']:3d}  Q {row['q']:7.2f}  return {row['return']:7.2f}  at {row['xy']}")
