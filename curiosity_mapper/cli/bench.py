"""``bench env|slam|learner|transport|serve``: throughput figures, measured in one run."""

from __future__ import annotations

import sys
from pathlib import Path

from curiosity_mapper.cli.base import emit, log
from curiosity_mapper.common.errors import ConfigError


def add_commands(sub) -> None:
    p = sub.add_parser("bench", help="throughput figures, measured in one run")
    which = p.add_subparsers(
        dest="bench", required=True, metavar="{env,slam,learner,transport,serve}"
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
    t.add_argument("--json", action="store_true", help="print one JSON object last")
    t.set_defaults(handler=_run_bench_transport)
    sv = which.add_parser("serve", help="policy serving latency over HTTP and Zenoh (loopback)")
    sv.add_argument("--checkpoint", default="results/policies/curiosity_env1.pt")
    sv.add_argument("--requests", type=int, default=2000, help="requests per interface")
    sv.add_argument("--batch", type=int, default=1, help="observations per request")
    sv.add_argument("--json", action="store_true", help="print one JSON object last")
    sv.set_defaults(handler=_run_bench_serve)


def _run_bench_learner(args) -> None:
    from curiosity_mapper.bench.learner import bench_learner

    if args.updates < 1 or args.rounds < 1 or args.threads < 1:
        raise ConfigError("bench learner: --updates, --rounds and --threads must be >= 1")
    try:
        batches = tuple(int(b) for b in args.batch_sizes.split(","))
    except ValueError:
        raise ConfigError(f"bench learner: --batch-sizes {args.batch_sizes!r}: not integers")
    if not batches or min(batches) < 1:
        raise ConfigError("bench learner: --batch-sizes must be >= 1")
    result = bench_learner(
        args.updates, args.rounds, args.threads, log=log, batches=batches, device=args.device
    )
    emit(result, args.json)


def _run_bench_transport(args) -> None:
    from curiosity_mapper.bench.learner import bench_transport

    if args.transitions < 1 or args.batch_size < 1:
        raise ConfigError("bench transport: --transitions and --batch-size must be >= 1")
    emit(bench_transport(args.transitions, args.batch_size, log=log), args.json)


def _run_bench_serve(args) -> None:
    from curiosity_mapper.bench.serve import bench_serve

    if args.requests < 10 or args.batch < 1:
        raise ConfigError("bench serve: --requests must be >= 10 and --batch >= 1")
    if not Path(args.checkpoint).is_file():
        raise ConfigError(f"bench serve: no such policy file: {args.checkpoint}")
    emit(bench_serve(args.checkpoint, args.requests, args.batch, log=log), args.json)


def _run_bench_env(args) -> None:
    from curiosity_mapper.bench.env import bench_env

    if args.steps < 1:
        raise ConfigError("bench env: --steps must be >= 1")
    print(f"[bench env] {args.steps} steps on {args.world} ...", file=sys.stderr)
    emit(bench_env(args.world, args.steps, args.seed), args.json)
