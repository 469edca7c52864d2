"""``worlds`` (list, picture, build, generate apartments) and ``monitor`` (watch a run)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from curiosity_mapper.cli.base import emit, log
from curiosity_mapper.common.config import add_arguments, from_namespace
from curiosity_mapper.common.errors import ConfigError

# -- worlds -------------------------------------------------------------------


def add_commands(commands) -> None:
    commands.add("worlds", "list, picture, build or generate apartment worlds", _add_worlds)
    commands.add(
        "monitor", "watch a run: live dashboard, --once --json, --raw, --map", _add_monitor
    )
    commands.add(
        "acl", "write a run's router config: logins and least-privilege rules per role", _add_acl
    )
    commands.add(
        "signing-key",
        "make the Ed25519 pair the learner signs weights with (--sign-key / --verify-key)",
        _add_signing_key,
    )


# -- acl ------------------------------------------------------------------------


def _add_acl(p) -> None:
    p.add_argument("--namespace", required=True, help="the run's namespace (key prefix)")
    p.add_argument(
        "--credentials",
        required=True,
        help="user:password per line, one login per role (the router reads it at start)",
    )
    p.add_argument("--router-user", default="router")
    p.add_argument("--router-password", default="change-me-router")
    p.add_argument("--out", type=Path, default=None, help="file to write (default: stdout)")
    p.set_defaults(handler=_run_acl)


def _add_signing_key(p) -> None:
    p.add_argument("--out", type=Path, required=True, help="folder for the two PEM files")
    p.set_defaults(handler=_run_signing_key)


def _run_signing_key(args) -> None:
    from curiosity_mapper.common.signing import generate

    try:
        private, public = generate(args.out)
    except OSError as exc:
        raise ConfigError(f"cannot write keys to {args.out}: {exc.strerror}") from exc
    print(f"learner --sign-key {private}\nactor/serve --verify-key {public}")


def _run_acl(args) -> None:
    from curiosity_mapper.common import acl
    from curiosity_mapper.common.files import atomic_write_text

    cfg = acl.router_config(
        args.namespace, args.credentials, args.router_user, args.router_password
    )
    text = acl.render(cfg, args.namespace, args.credentials)
    if args.out is None:
        print(text, end="")
        return
    try:
        atomic_write_text(args.out, text)
    except OSError as exc:
        raise ConfigError(f"cannot write {args.out}: {exc.strerror}") from exc
    print(args.out)


def _add_worlds(p) -> None:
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
    from curiosity_mapper.common.catalog import resolve_world
    from curiosity_mapper.common.world import BUILTIN_WORLDS, REAL_WORLDS

    worlds = [_world_summary(resolve_world(n)) for n in BUILTIN_WORLDS + REAL_WORLDS]
    if args.json:
        print(json.dumps({"worlds": worlds}))
    else:
        for w in worlds:
            print(
                f"{w['name']}: {w['floor_area_m2']} m2 of floor, {w['size_m']} m, "
                f"{len(w['starts'])} starts"
            )


def _run_worlds_show(args) -> None:
    from curiosity_mapper.common.catalog import resolve_world

    world = resolve_world(args.world)
    from curiosity_mapper.common.render import save_world_png

    save_world_png(args.out, world)
    print(args.out)


def _run_worlds_build(args) -> None:
    from curiosity_mapper.common.apartments import build_builtin
    from curiosity_mapper.common.world import BUILTIN_DIR

    for path in build_builtin(args.out or BUILTIN_DIR):
        print(path)


def _run_worlds_generate(args) -> None:
    from curiosity_mapper.common.apartments import generate_apartment
    from curiosity_mapper.common.world import save_world

    if args.count < 1:
        raise ConfigError("worlds generate: --count must be >= 1")
    for seed in range(args.seed, args.seed + args.count):
        try:
            world = generate_apartment(seed, (args.min_area, args.max_area))
        except ValueError as exc:
            raise ConfigError(f"worlds generate: {exc}") from exc
        world.name = f"procedural_{seed}"
        print(save_world(world, args.out / f"procedural_{seed}.yaml"))


# -- monitor ------------------------------------------------------------------


def _add_monitor(p) -> None:
    from curiosity_mapper.common.transport import add_zenoh_arguments
    from curiosity_mapper.monitor import MonitorConfig

    add_zenoh_arguments(p)
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--once", action="store_true", help="listen --wait seconds, print one snapshot, exit"
    )
    mode.add_argument(
        "--raw",
        nargs="?",
        const="",
        metavar="KEYEXPR",
        help="print decoded messages on KEYEXPR (default: <ns>/**)",
    )
    mode.add_argument("--map", metavar="ACTOR", help="save ACTOR's current SLAM map (--out)")
    mode.add_argument(
        "--foxglove",
        action="store_true",
        help="a live Foxglove WebSocket server fed from the run (ws://HOST:PORT)",
    )
    p.add_argument("--port", type=int, default=8765, help="--foxglove: WebSocket port")
    p.add_argument("--host", default="127.0.0.1", help="--foxglove: address to bind")
    p.add_argument(
        "--map-every", type=float, default=2.0, help="--foxglove: seconds between SLAM maps"
    )
    p.add_argument("--out", type=Path, default=None, help="--map: the PNG to write")
    p.add_argument("--limit", type=int, default=0, help="--raw: stop after N messages")
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    add_arguments(p, MonitorConfig)
    p.set_defaults(handler=_run_monitor)


def _run_monitor(args) -> None:
    from curiosity_mapper import monitor
    from curiosity_mapper.common.keys import telemetry_pattern
    from curiosity_mapper.common.process import run_role
    from curiosity_mapper.common.transport import options_from_args

    cfg = from_namespace(monitor.MonitorConfig, args)
    zopts = options_from_args(args)
    if cfg.wait <= 0 or cfg.refresh <= 0 or cfg.silent_after <= 0:
        raise ConfigError("monitor: --wait, --refresh and --silent-after must be > 0")
    if args.foxglove:
        from curiosity_mapper.live import serve_foxglove

        if not 0 <= args.port <= 65535 or args.map_every <= 0:
            raise ConfigError("monitor --foxglove: --port in 0-65535, --map-every > 0")
        run_role(lambda stop: serve_foxglove(zopts, args.host, args.port, args.map_every, stop))
    elif args.map is not None:
        out = args.out or Path(f"runs/monitor/{args.map}_map.png")
        emit(monitor.save_map(zopts, cfg, args.map, out), args.json)
    elif args.raw is not None:
        key = args.raw or telemetry_pattern(zopts.namespace)
        run_role(lambda stop: monitor.raw(zopts, key, stop, limit=args.limit))
    elif args.once or args.json:
        doc = monitor.watch_once(zopts, cfg)
        if not (doc["alive"] or doc["actors"] or doc["learner"] or doc["slam"]):
            log(
                f"[monitor] nothing heard in namespace '{zopts.namespace}' within {cfg.wait} s:"
                " no run there, or another --namespace"
            )
        if args.json:
            print(json.dumps(doc), flush=True)
        else:
            from rich.console import Console

            view = monitor.render(doc, doc["telemetry_dropped"])
            # piped, rich would cut the tables to 80 columns: as wide as they are
            wide = None if sys.stdout.isatty() else Console(width=10_000).measure(view).maximum
            Console(width=wide).print(view)
    else:
        run_role(lambda stop: monitor.dashboard(zopts, cfg, stop))
