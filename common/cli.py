"""``curiosity-mapper``: one console script, one subcommand per role or task.

Commands that report figures take ``--json`` and then print exactly one JSON
object as the last line of standard output; progress goes to standard error.
Handlers import their role's package lazily so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from common.config import add_arguments, from_namespace


def _emit(result: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(result), flush=True)
    else:
        width = max(len(k) for k in result)
        for key, value in result.items():
            print(f"{key:<{width}}  {value}")


# -- demo ---------------------------------------------------------------------


def _add_demo(sub) -> None:
    from actors.env import EnvConfig

    p = sub.add_parser("demo", help="run one episode with a hand-written policy and save a picture")
    p.add_argument("--policy", choices=["wander", "random"], default="wander")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="folder for the picture")
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    add_arguments(p, EnvConfig)
    p.set_defaults(handler=_run_demo)


def _run_demo(args) -> None:
    from actors.demo import run_demo
    from actors.env import EnvConfig

    _emit(run_demo(from_namespace(EnvConfig, args), args.policy, args.seed, args.out), args.json)


# -- bench --------------------------------------------------------------------


def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="throughput figures, measured in one run")
    which = p.add_subparsers(dest="bench", required=True,
                             metavar="{env,slam,learner,transport,serve}")  # fmt: skip
    env = which.add_parser(
        "env", help="simulation + LiDAR (+ known-pose mapping) steps/s, one core"
    )
    env.add_argument("--world", default="env1")
    env.add_argument("--steps", type=int, default=50_000, help="steps per measurement")
    env.add_argument("--seed", type=int, default=0)
    env.add_argument("--json", action="store_true", help="print one JSON object last")
    env.set_defaults(handler=_run_bench_env)
    _add_bench_slam(which)
    _add_bench_learner_transport(which)


def _add_bench_slam(which) -> None:
    p = which.add_parser("slam", help="RBPF accuracy (ATE vs odometry, completeness) and speed")
    p.add_argument("--world", default="env2")
    p.add_argument("--particles", type=int, default=80)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--zenoh-updates", type=int, default=100,
                   help="updates sent through a SLAM service process (0: skip)")  # fmt: skip
    p.add_argument("--repeats", type=int, default=3,
                   help="timed runs per thread count; the best is reported")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("runs/bench/slam.png"), help="picture")
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.set_defaults(handler=_run_bench_slam)


def _run_bench_slam(args) -> None:
    from common.world import resolve_world
    from slam_service.bench import bench_slam

    if args.particles < 1 or args.repeats < 1:
        raise SystemExit("bench slam: --particles and --repeats must be >= 1")
    result = bench_slam(
        resolve_world(args.world), args.particles, args.seed, args.out, args.zenoh_updates,
        args.repeats, log=lambda m: print(m, file=sys.stderr),
    )  # fmt: skip
    _emit(result, args.json)


def _add_bench_learner_transport(which) -> None:
    p = which.add_parser("learner", help="learner updates/s vs a plain PyTorch DDPG loop")
    p.add_argument("--updates", type=int, default=500, help="updates per round")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.set_defaults(handler=_run_bench_learner)
    t = which.add_parser("transport", help="actor -> learner transitions/s over Zenoh, lost count")
    t.add_argument("--transitions", type=int, default=200_000)
    t.add_argument("--batch-size", type=int, default=256)
    t.add_argument("--json", action="store_true", help="print one JSON object last")
    t.set_defaults(handler=_run_bench_transport)
    sv = which.add_parser("serve", help="policy serving latency over HTTP and Zenoh (loopback)")
    sv.add_argument("--checkpoint", default="results/policies/curiosity_env1.pt")
    sv.add_argument("--requests", type=int, default=2000, help="requests per interface")
    sv.add_argument("--batch", type=int, default=1, help="observations per request")
    sv.add_argument("--json", action="store_true", help="print one JSON object last")
    sv.set_defaults(handler=_run_bench_serve)


def _run_bench_learner(args) -> None:
    from learner.bench import bench_learner

    if args.updates < 1 or args.rounds < 1:
        raise SystemExit("bench learner: --updates and --rounds must be >= 1")
    _emit(bench_learner(args.updates, args.rounds, args.threads, log=_log), args.json)


def _run_bench_transport(args) -> None:
    from learner.bench import bench_transport

    if args.transitions < 1 or args.batch_size < 1:
        raise SystemExit("bench transport: --transitions and --batch-size must be >= 1")
    _emit(bench_transport(args.transitions, args.batch_size, log=_log), args.json)


def _run_bench_serve(args) -> None:
    from learner.bench_serve import bench_serve

    if args.requests < 10 or args.batch < 1:
        raise SystemExit("bench serve: --requests must be >= 10 and --batch >= 1")
    if not Path(args.checkpoint).is_file():
        raise SystemExit(f"bench serve: no such policy file: {args.checkpoint}")
    _emit(bench_serve(args.checkpoint, args.requests, args.batch, log=_log), args.json)


def _log(message: str) -> None:
    print(message, file=sys.stderr)


def _run_bench_env(args) -> None:
    from actors.bench_env import bench_env

    if args.steps < 1:
        raise SystemExit("bench env: --steps must be >= 1")
    print(f"[bench env] {args.steps} steps on {args.world} ...", file=sys.stderr)
    _emit(bench_env(args.world, args.steps, args.seed), args.json)


# -- slam -------------------------------------------------------------------


def _add_slam(sub) -> None:
    from common.transport import add_zenoh_arguments
    from slam_service.sessions import SlamServiceConfig

    p = sub.add_parser("slam", help="run the RBPF SLAM service (one process, many sessions)")
    add_zenoh_arguments(p)
    add_arguments(p, SlamServiceConfig)
    p.set_defaults(handler=_run_slam)


def _run_slam(args) -> None:
    from common.transport import options_from_args
    from slam_service.service import main as slam_main
    from slam_service.sessions import SlamServiceConfig

    slam_main(from_namespace(SlamServiceConfig, args), options_from_args(args))


# -- router, learner, actor, train -------------------------------------------


def _add_router(sub) -> None:
    from common.transport import add_zenoh_arguments

    p = sub.add_parser("router", help="a Zenoh router (python, router mode) for multi-host runs")
    add_zenoh_arguments(p)
    p.set_defaults(handler=_run_router)


def _run_router(args) -> None:
    from common.router import main as router_main
    from common.transport import options_from_args

    router_main(options_from_args(args))


def _add_learner(sub) -> None:
    from common.transport import add_zenoh_arguments
    from learner.service import LearnerConfig

    p = sub.add_parser("learner", help="the DDPG learner process (replay, updates, weights)")
    add_zenoh_arguments(p)
    add_arguments(p, LearnerConfig)
    p.set_defaults(handler=_run_learner)


def _run_learner(args) -> None:
    from common.transport import options_from_args
    from learner.service import LearnerConfig
    from learner.service import main as learner_main

    learner_main(from_namespace(LearnerConfig, args), options_from_args(args))


def _add_actor(sub) -> None:
    from actors.actor import ActorConfig
    from common.transport import add_zenoh_arguments

    p = sub.add_parser(
        "actor", help="one actor process: a simulated apartment streaming experience"
    )
    add_zenoh_arguments(p)
    add_arguments(p, ActorConfig, flatten=("env",), aliases={"actor_id": "--id"})
    p.set_defaults(handler=_run_actor)


def _run_actor(args) -> None:
    from actors.actor import ActorConfig
    from actors.actor import main as actor_main
    from common.transport import options_from_args

    actor_main(from_namespace(ActorConfig, args, flatten=("env",)), options_from_args(args))


def _add_train(sub) -> None:
    p = sub.add_parser("train", help="train: SLAM service, learner and actors as processes")
    p.add_argument("--local", action="store_true", required=True,
                   help="run every role on this machine over Zenoh on loopback")  # fmt: skip
    p.add_argument("--actors", type=int, default=2)
    p.add_argument("--reward", choices=["curiosity", "sparse", "oracle", "infogain"],
                   default="curiosity")  # fmt: skip
    p.add_argument("--start", choices=["fixed", "random"], default="fixed")
    p.add_argument("--world", default="env1")
    goal = p.add_mutually_exclusive_group(required=True)
    goal.add_argument("--episodes", type=int, default=0, help="stop after N episodes in all")
    goal.add_argument("--steps", type=int, default=0, help="stop after N env steps in all")
    p.add_argument("--out", type=Path, default=Path("runs/train"))
    p.add_argument("--namespace", default="", help="key prefix (default: local<port>)")
    p.add_argument("--port", type=int, default=0,
                   help="the router's loopback port (default: a free one)")  # fmt: skip
    p.add_argument("--resume", action="store_true", help="learner continues from --out")
    p.add_argument("--seed", type=int, default=0)
    for role in ("learner", "actor", "slam"):
        p.add_argument(f"--{role}-arg", action="append", default=[], metavar="FLAG",
                       help=f"extra flag for every {role} process (repeatable), "
                       f"e.g. --{role}-arg=--seed=3")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.set_defaults(handler=_run_train)


def _run_train(args) -> None:
    from common.launch import LocalRun, train_local

    run = LocalRun(
        actors=args.actors, reward=args.reward, start=args.start, world=args.world,
        episodes=args.episodes, steps=args.steps, out=args.out, namespace=args.namespace,
        resume=args.resume, seed=args.seed, learner_args=args.learner_arg,
        actor_args=args.actor_arg, slam_args=args.slam_arg, quiet=args.quiet,
        port=args.port,
    )  # fmt: skip
    result = train_local(run)
    _emit(result, args.json)
    failed = {n: c for n, c in result["exit_codes"].items() if c not in (0, None)}
    if failed:
        print(f"curiosity-mapper train: roles failed: {failed} (logs in {run.out}/logs)",
              file=sys.stderr)  # fmt: skip
        raise SystemExit(1)


# -- worlds -------------------------------------------------------------------


def _add_worlds(sub) -> None:
    p = sub.add_parser("worlds", help="list, picture, build or generate apartment worlds")
    which = p.add_subparsers(dest="worlds", required=True, metavar="{list,show,build,generate}")
    ls = which.add_parser("list", help="built-in worlds with floor area and starts")
    ls.add_argument("--json", action="store_true")
    ls.set_defaults(handler=_run_worlds_list)
    show = which.add_parser("show", help="save a PNG of a world with its starts")
    show.add_argument("world", help="env1|env2|env3, procedural:SEED or a YAML path")
    show.add_argument("--out", type=Path, required=True, help="PNG path")
    show.set_defaults(handler=_run_worlds_show)
    build = which.add_parser("build", help="rewrite the shipped env1-3 map files from their plans")
    build.add_argument("--out", type=Path, default=None, help="folder (default: common/maps)")
    build.set_defaults(handler=_run_worlds_build)
    gen = which.add_parser("generate", help="write procedural apartments as map_server files")
    gen.add_argument("--seed", type=int, default=0, help="first seed")
    gen.add_argument("--count", type=int, default=1)
    gen.add_argument("--min-area", type=float, default=50.0, help="m2")
    gen.add_argument("--max-area", type=float, default=90.0, help="m2")
    gen.add_argument("--out", type=Path, required=True, help="folder")
    gen.set_defaults(handler=_run_worlds_generate)


def _world_summary(world) -> dict:
    return {
        "name": world.name,
        "floor_area_m2": round(world.floor_area(), 2),
        "footprint_cells": world.footprint_cells(),
        "size_m": [
            round(world.extent[1] - world.extent[0], 2),
            round(world.extent[3] - world.extent[2], 2),
        ],
        "starts": [[round(float(v), 3) for v in s] for s in world.starts],
    }


def _run_worlds_list(args) -> None:
    from common.world import BUILTIN_WORLDS, resolve_world

    worlds = [_world_summary(resolve_world(n)) for n in BUILTIN_WORLDS]
    if args.json:
        print(json.dumps({"worlds": worlds}))
    else:
        for w in worlds:
            print(
                f"{w['name']}: {w['floor_area_m2']} m2 of floor, {w['size_m']} m, "
                f"{len(w['starts'])} starts"
            )


def _run_worlds_show(args) -> None:
    from common.world import resolve_world

    world = resolve_world(args.world)
    _draw_world(Path(args.out), world)
    print(args.out)


def _draw_world(path: Path, world) -> None:
    """The world with its numbered starts (save_png is about runs, not worlds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from common.render import FLOOR, WALL

    xmin, xmax, ymin, ymax = world.extent
    img = np.where(world.solid[..., None].astype(bool), WALL, FLOOR).astype(np.uint8)
    fig, ax = plt.subplots(figsize=(6, 6 * (ymax - ymin) / (xmax - xmin) + 0.5), dpi=100)
    ax.imshow(img, origin="lower", extent=(xmin, xmax, ymin, ymax), interpolation="nearest")
    for i, (x, y, th) in enumerate(world.starts):
        ax.annotate("", (x + 0.5 * np.cos(th), y + 0.5 * np.sin(th)), (x, y),
                    arrowprops={"arrowstyle": "->", "color": "#d62728", "lw": 1.5})  # fmt: skip
        ax.plot(x, y, "o", color="#d62728")
        ax.text(x + 0.15, y + 0.15, str(i), color="#d62728", fontsize=11, weight="bold")
    ax.set_title(
        f"{world.name}: {world.floor_area():.1f} m2 of floor, starts 0-{len(world.starts) - 1}"
    )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def _run_worlds_build(args) -> None:
    from common.apartments import build_builtin
    from common.world import BUILTIN_DIR

    for path in build_builtin(args.out or BUILTIN_DIR):
        print(path)


def _run_worlds_generate(args) -> None:
    from common.apartments import generate_apartment
    from common.world import save_world

    if args.count < 1:
        raise SystemExit("worlds generate: --count must be >= 1")
    for seed in range(args.seed, args.seed + args.count):
        try:
            world = generate_apartment(seed, (args.min_area, args.max_area))
        except ValueError as exc:
            raise SystemExit(f"worlds generate: {exc}") from exc
        world.name = f"procedural_{seed}"
        print(save_world(world, args.out / f"procedural_{seed}.yaml"))


# -- evaluate -----------------------------------------------------------------


def _add_evaluate(sub) -> None:
    p = sub.add_parser("evaluate", help="the paper's test protocol: K starts x R runs per world")
    p.add_argument("--policy", required=True, help="a policy file / checkpoint, frontier, random")
    p.add_argument("--world", default="env2,env3", help="comma-separated worlds")
    p.add_argument("--starts", type=int, default=4, help="the first K starts of each world")
    p.add_argument("--runs", type=int, default=3, help="runs per start")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-actions", type=int, default=500)
    p.add_argument("--completeness-goal", type=float, default=0.99,  # actors.evaluate.EVAL_GOAL
                   help="a run ends when the SLAM map reaches this (training: 0.93)")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("runs/evaluate"),
                   help="pictures, <policy>.json and <policy>.md")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.set_defaults(handler=_run_evaluate)


def _run_evaluate(args) -> None:
    from actors.env import EnvConfig
    from actors.evaluate import evaluate, markdown_table, policy_label

    worlds = [w for w in args.world.split(",") if w]
    if not worlds:
        raise SystemExit("evaluate: --world needs at least one world")
    if not 0 < args.completeness_goal <= 1 or args.max_actions < 1:
        raise SystemExit("evaluate: --completeness-goal must be in (0, 1], --max-actions >= 1")
    env_cfg = EnvConfig(max_actions=args.max_actions, completeness_goal=args.completeness_goal)
    doc = evaluate(args.policy, worlds, args.starts, args.runs, args.out, env_cfg, args.seed,
                   log=_log)  # fmt: skip
    if args.json:
        print(json.dumps(doc), flush=True)
    else:
        print(markdown_table({policy_label(args.policy): doc}), end="")


def _add_probe(sub) -> None:
    p = sub.add_parser("probe", help="a checkpoint's critic Q against the return it predicts")
    p.add_argument("--checkpoint", required=True, help="a training checkpoint (ckpt_*.pt)")
    p.add_argument("--world", default="env1")
    p.add_argument("--start", type=int, default=0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.set_defaults(handler=_run_probe)


def _run_probe(args) -> None:
    from learner.probe import probe

    if not Path(args.checkpoint).is_file():
        raise SystemExit(f"probe: no such checkpoint: {args.checkpoint}")
    doc = probe(args.checkpoint, args.world, args.start, args.seed)
    if args.json:
        print(json.dumps(doc), flush=True)
        return
    print(f"{doc['checkpoint']} on {doc['world']} start {doc['start']}: completeness "
          f"{100 * doc['completeness']:.1f} %, {doc['actions']} actions; Q at the start "
          f"{doc['q_start']:.2f} vs return {doc['return_start']:.2f}; mean Q over the "
          f"{doc['actions_with_no_return_left']} actions with no return left: "
          f"{doc['q_mean_where_no_return_left']}")  # fmt: skip
    for row in doc["steps"]:
        print(f"  t {row['t']:3d}  Q {row['q']:7.2f}  return {row['return']:7.2f}  at {row['xy']}")


# -- reproduce ----------------------------------------------------------------


def _add_reproduce(sub) -> None:
    p = sub.add_parser(
        "reproduce", help="the paper's protocol: train variants, evaluate, RESULTS.md"
    )
    p.add_argument("--out", type=Path, default=Path("results"))
    p.add_argument("--episodes", type=int, default=400, help="training episodes per variant")
    p.add_argument("--variants", default="curiosity,sparse,oracle,infogain")
    p.add_argument("--start-modes", default="fixed,random")
    p.add_argument("--eval-worlds", default="env2,env3")
    p.add_argument("--eval-starts", type=int, default=4)
    p.add_argument("--eval-runs", type=int, default=3)
    p.add_argument("--eval-max-actions", type=int, default=500)
    p.add_argument("--baselines", default="frontier", help="frontier, random (comma-separated)")
    p.add_argument("--procedural", type=int, default=0, help="procedural apartments (0: skip)")
    p.add_argument("--train-arg", action="append", default=[],
                   help="passed to every train --local (repeatable)")  # fmt: skip
    p.add_argument(
        "--no-train",
        action="store_true",
        help="train nothing: evaluate and tabulate the runs already under OUT/runs",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.set_defaults(handler=_run_reproduce)


def _run_reproduce(args) -> None:
    from common.reproduce import Plan, reproduce

    def items(text: str) -> list[str]:
        return [t for t in text.split(",") if t]

    plan = Plan(out=args.out, episodes=args.episodes, variants=items(args.variants),
                starts=items(args.start_modes), eval_worlds=items(args.eval_worlds),
                eval_starts=args.eval_starts, eval_runs=args.eval_runs,
                eval_max_actions=args.eval_max_actions,
                baselines=items(args.baselines), procedural=args.procedural,
                train_args=args.train_arg, no_train=args.no_train)  # fmt: skip
    _emit(reproduce(plan, log=_log), args.json)


# -- serve ------------------------------------------------------------------


def _add_serve(sub) -> None:
    from common.transport import add_zenoh_arguments
    from learner.serve import ServeConfig

    p = sub.add_parser("serve", help="serve a policy over Zenoh and HTTP (POST /act)")
    add_zenoh_arguments(p)
    add_arguments(p, ServeConfig)
    p.set_defaults(handler=_run_serve)


def _run_serve(args) -> None:
    from common.transport import options_from_args
    from learner.serve import ServeConfig
    from learner.serve import main as serve_main

    cfg = from_namespace(ServeConfig, args)
    if cfg.checkpoint and not Path(cfg.checkpoint).is_file():
        raise SystemExit(f"serve: no such policy file: {cfg.checkpoint}")
    serve_main(cfg, options_from_args(args))


# -- monitor ------------------------------------------------------------------


def _add_monitor(sub) -> None:
    from common.monitor import MonitorConfig
    from common.transport import add_zenoh_arguments

    p = sub.add_parser("monitor", help="watch a run: live dashboard, --once --json, --raw, --map")
    add_zenoh_arguments(p)
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--once", action="store_true",
                      help="listen --wait seconds, print one snapshot, exit")  # fmt: skip
    mode.add_argument("--raw", nargs="?", const="", metavar="KEYEXPR",
                      help="print decoded messages on KEYEXPR (default: <ns>/**)")  # fmt: skip
    mode.add_argument("--map", metavar="ACTOR", help="save ACTOR's current SLAM map (--out)")
    p.add_argument("--out", type=Path, default=None, help="--map: the PNG to write")
    p.add_argument("--limit", type=int, default=0, help="--raw: stop after N messages")
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    add_arguments(p, MonitorConfig)
    p.set_defaults(handler=_run_monitor)


def _run_monitor(args) -> None:
    from common import monitor
    from common.keys import telemetry_pattern
    from common.process import run_role
    from common.transport import options_from_args

    cfg = from_namespace(monitor.MonitorConfig, args)
    zopts = options_from_args(args)
    if cfg.wait <= 0 or cfg.refresh <= 0 or cfg.silent_after <= 0:
        raise SystemExit("monitor: --wait, --refresh and --silent-after must be > 0")
    if args.map is not None:
        out = args.out or Path(f"runs/monitor/{args.map}_map.png")
        _emit(monitor.save_map(zopts, cfg, args.map, out), args.json)
    elif args.raw is not None:
        key = args.raw or telemetry_pattern(zopts.namespace)
        run_role(lambda stop: monitor.raw(zopts, key, stop, limit=args.limit))
    elif args.once or args.json:
        doc = monitor.watch_once(zopts, cfg)
        if args.json:
            print(json.dumps(doc), flush=True)
        else:
            from rich.console import Console

            Console().print(monitor.render(doc, doc["telemetry_dropped"]))
    else:
        run_role(lambda stop: monitor.dashboard(zopts, cfg, stop))


# -- entry point --------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="curiosity-mapper",
        description="Curiosity-driven RL exploration of unknown apartments with RBPF SLAM.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_demo(sub)
    _add_bench(sub)
    _add_slam(sub)
    _add_router(sub)
    _add_learner(sub)
    _add_actor(sub)
    _add_train(sub)
    _add_evaluate(sub)
    _add_probe(sub)
    _add_reproduce(sub)
    _add_serve(sub)
    _add_monitor(sub)
    _add_worlds(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from common.world import WorldError

    try:
        args.handler(args)
    except (WorldError, ValueError) as exc:
        print(f"curiosity-mapper: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
