"""``bench env|slam|learner|transport|serve|train``: throughput figures, measured in one run."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from curiosity_mapper.cli.base import emit, log
from curiosity_mapper.common.errors import ConfigError


def add_commands(commands) -> None:
    commands.add("bench", "throughput figures, measured in one run", _add_bench)


def _add_bench(p) -> None:
    which = p.add_subparsers(
        dest="bench", required=True, metavar="{env,slam,learner,transport,serve,train,explore}"
    )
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
    _add_bench_train(which)
    _add_bench_explore(which)


def _add_bench_explore(which) -> None:
    p = which.add_parser(
        "explore",
        help="one control step of explorers and planners (ms, one thread): mean and p99",
    )
    p.add_argument(
        "--policy",
        default="info-gain,nearest",
        help="comma-separated planners or explorer files; the ratio is the first's mean "
        "step time over each other's",
    )
    p.add_argument(
        "--world",
        default="env2,aws-small-house,aws-bookstore",
        help="comma-separated worlds, one episode each from start 0 (default: %(default)s)",
    )
    p.add_argument(
        "--poses",
        choices=["rbpf", "truth"],
        default="truth",
        help="the episode's poses and map: known (the default) or the RBPF's, as in the "
        "test protocol (the filter's own time is not counted in the step)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.set_defaults(handler=_run_bench_explore)


def _run_bench_explore(args) -> None:
    from curiosity_mapper.bench.explore import bench_explore

    policies = [s.strip() for s in args.policy.split(",") if s.strip()]
    worlds = [s.strip() for s in args.world.split(",") if s.strip()]
    if not policies or not worlds:
        raise ConfigError("bench explore: --policy and --world need at least one entry each")
    emit(bench_explore(policies, worlds, args.poses, log=log), args.json)


def _add_bench_train(which) -> None:
    p = which.add_parser(
        "train",
        help="train --local throughput for N actors, RBPF and known poses: CPU per role, "
        "limiter waits, component capacities, bottleneck ratio",
    )
    p.add_argument("--actors", default="1,2,4", help="comma list of actor counts")
    p.add_argument("--poses", default="rbpf,truth", help="comma list: rbpf (SLAM service), truth")
    p.add_argument(
        "--steps-per-actor", type=int, default=1600, help="env steps of each actor per run"
    )
    p.add_argument("--min-size", type=int, default=300, help="the learner's replay minimum")
    p.add_argument("--json", action="store_true", help="one JSON object per configuration")
    p.set_defaults(handler=_run_bench_train)


def _run_bench_train(args) -> None:
    import json

    from curiosity_mapper.bench.train import bench_train

    actors = _int_list(args.actors, "bench train: --actors")
    poses = tuple(p.strip() for p in args.poses.split(","))
    if not poses or not set(poses) <= {"rbpf", "truth"}:
        raise ConfigError(f"bench train: --poses {args.poses!r}: use rbpf and/or truth")
    if args.min_size < 1 or args.steps_per_actor < args.min_size + 1000:
        raise ConfigError(
            "bench train: need --min-size >= 1 and --steps-per-actor >= --min-size + 1000 "
            "(the steady window starts after the replay's minimum and ends 640 steps early)"
        )

    def show(result: dict) -> None:
        if args.json:
            print(json.dumps(result), flush=True)
        else:
            emit(result, False)
            print()

    bench_train(actors, poses, args.steps_per_actor, args.min_size, log=log, on_result=show)


def _add_bench_slam(which) -> None:
    p = which.add_parser("slam", help="RBPF accuracy (ATE vs odometry, completeness) and speed")
    p.add_argument("--world", default="env2")
    p.add_argument("--particles", type=int, default=80)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--zenoh-updates",
        type=int,
        default=100,
        help="updates sent through a SLAM service process (0: skip)",
    )
    p.add_argument(
        "--repeats", type=int, default=3, help="timed runs per thread count; the best is reported"
    )
    p.add_argument("--out", type=Path, default=Path("runs/bench/slam.png"), help="picture")
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.set_defaults(handler=_run_bench_slam)


def _run_bench_slam(args) -> None:
    from curiosity_mapper.bench.slam import bench_slam
    from curiosity_mapper.common.catalog import resolve_world

    if args.particles < 1 or args.repeats < 1:
        raise ConfigError("bench slam: --particles and --repeats must be >= 1")
    result = bench_slam(
        resolve_world(args.world),
        args.particles,
        args.seed,
        args.out,
        args.zenoh_updates,
        args.repeats,
        log=lambda m: print(m, file=sys.stderr),
    )
    emit(result, args.json)


def _add_bench_learner_transport(which) -> None:
    p = which.add_parser("learner", help="learner updates/s vs a plain PyTorch DDPG loop")
    p.add_argument("--updates", type=int, default=300, help="updates per round at batch 64")
    p.add_argument("--rounds", type=int, default=3, help="rounds; the best of each loop counts")
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument(
        "--batch-sizes", default="64,256", help="comma list; the first gives the top-level figures"
    )
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"], help="torch device")
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.set_defaults(handler=_run_bench_learner)
    t = which.add_parser("transport", help="actor -> learner transitions/s over Zenoh, lost count")
    t.add_argument("--transitions", type=int, default=200_000)
    t.add_argument("--batch-size", type=int, default=256)
    t.add_argument(
        "--durable",
        action="store_true",
        help="also measure a learner that acks only after its write-ahead log's sync "
        "(durable_transitions_per_s), in the same run",
    )
    t.add_argument("--json", action="store_true", help="print one JSON object last")
    t.set_defaults(handler=_run_bench_transport)
    sv = which.add_parser("serve", help="policy serving latency over HTTP and Zenoh (loopback)")
    sv.add_argument("--checkpoint", default="results/policies/curiosity_env1.pt")
    sv.add_argument("--requests", type=int, default=2000, help="requests per interface")
    sv.add_argument("--batch", type=int, default=1, help="observations per request")
    sv.add_argument(
        "--connections",
        default="",
        help="under load instead: N concurrent clients per point, e.g. 1,16,128,256 "
        "(one JSON line per point and interface)",
    )
    sv.add_argument("--seconds", type=float, default=10.0, help="--connections: per point")
    sv.add_argument(
        "--server-arg",
        action="append",
        default=[],
        help="--connections: an extra serve flag, e.g. --server-arg=--batch-window=1",
    )
    sv.add_argument(
        "--load-generator",
        default="auto",
        choices=["auto", "wrk", "python"],
        help="--connections, HTTP: wrk (C, none of ours), the built-in asyncio client, or "
        "auto (wrk where installed)",
    )
    sv.add_argument("--json", action="store_true", help="print one JSON object last")
    sv.set_defaults(handler=_run_bench_serve)


def _run_bench_learner(args) -> None:
    from curiosity_mapper.bench.learner import bench_learner

    if args.updates < 1 or args.rounds < 1 or args.threads < 1:
        raise ConfigError("bench learner: --updates, --rounds and --threads must be >= 1")
    batches = _int_list(args.batch_sizes, "bench learner: --batch-sizes")
    result = bench_learner(
        args.updates, args.rounds, args.threads, log=log, batches=batches, device=args.device
    )
    emit(result, args.json)


def _run_bench_transport(args) -> None:
    from curiosity_mapper.bench.learner import bench_transport

    if args.transitions < 1 or args.batch_size < 1:
        raise ConfigError("bench transport: --transitions and --batch-size must be >= 1")
    emit(
        bench_transport(args.transitions, args.batch_size, log=log, durable=args.durable),
        args.json,
    )


def _run_bench_serve(args) -> None:
    from curiosity_mapper.bench.serve import bench_serve

    if args.requests < 10 or args.batch < 1:
        raise ConfigError("bench serve: --requests must be >= 10 and --batch >= 1")
    if not Path(args.checkpoint).is_file():
        raise ConfigError(f"bench serve: no such policy file: {args.checkpoint}")
    if args.connections:
        from curiosity_mapper.bench.serve import bench_serve_load

        points = _int_list(args.connections, "bench serve: --connections")
        if not args.seconds > 0:
            raise ConfigError("bench serve: --seconds must be > 0")
        records = bench_serve_load(
            args.checkpoint,
            list(points),
            args.seconds,
            log=log,
            extra=args.server_arg,
            generator=args.load_generator,
        )
        for record in records:
            if args.json:
                print(json.dumps(record), flush=True)
            else:
                print(
                    f"{record['interface']:<6} {record['connections']:>4} connections: "
                    f"{record['requests_per_s']:>8} req/s  p50 {record['p50_ms']} ms  "
                    f"p99 {record['p99_ms']} ms  errors {record['errors']}  "
                    f"mean batch {record['mean_batch']}"
                )
        return
    emit(bench_serve(args.checkpoint, args.requests, args.batch, log=log), args.json)


def _run_bench_env(args) -> None:
    from curiosity_mapper.bench.env import bench_env

    if args.steps < 1:
        raise ConfigError("bench env: --steps must be >= 1")
    print(f"[bench env] {args.steps} steps on {args.world} ...", file=sys.stderr)
    emit(bench_env(args.world, args.steps, args.seed), args.json)


def _int_list(text: str, what: str) -> tuple[int, ...]:
    """A comma list of integers >= 1, or a ConfigError naming the flag."""
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"{what} {text!r}: not a comma list of integers") from None
    if min(values) < 1:
        raise ConfigError(f"{what} {text!r}: every value must be >= 1")
    return values
