"""``train`` (every role on this machine: ``--local`` over Zenoh, ``--serial``
in one process), ``reproduce`` (the paper's protocol end to end) and
``config`` (the named configurations: list, show)."""

from __future__ import annotations

import argparse
import json
import textwrap
from pathlib import Path

from curiosity_mapper.cli.base import add_json, emit, log
from curiosity_mapper.common.config import add_arguments, from_namespace, namespace_values
from curiosity_mapper.common.errors import RunFailed

# Flags of `train` that set a role's field: the contract's shortcuts.
TRAIN_SHORTCUTS = {
    "world": "actor.env.world",
    "start": "actor.env.start",
    "reward": "actor.env.reward",
}


def add_commands(commands) -> None:
    commands.add("train", "train: SLAM service, learner and actors on this machine", _add_train)
    commands.add(
        "reproduce", "the paper's protocol: train variants, evaluate, RESULTS.md", _add_reproduce
    )
    commands.add("config", "the named configurations: list them, show one resolved", _add_config)
    commands.add(
        "train-explorer",
        "train the learned explorer (collect, fit, validate) from a named configuration",
        _add_train_explorer,
    )


def _add_train(p) -> None:
    from curiosity_mapper.cli.roles import add_config_arguments
    from curiosity_mapper.common.config import add_key_flags
    from curiosity_mapper.run_config import RunConfig, TrainConfig

    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument(
        "--local", action="store_true", help="every role its own process, over Zenoh on loopback"
    )
    mode.add_argument(
        "--serial",
        action="store_true",
        help="every role in this one process, no Zenoh (tests, debugging)",
    )
    add_config_arguments(p)
    add_arguments(p, RunConfig)
    add_key_flags(p, TrainConfig, TRAIN_SHORTCUTS)
    add_json(p)
    p.set_defaults(handler=_run_train)


def resolve_train(args: argparse.Namespace):
    """The run's :class:`TrainConfig`: the named configuration, then its
    ``--set`` overrides, then the flags given (as overrides of their keys). A
    budget given on the command line (episodes or steps) replaces the file's,
    whichever kind that was."""
    from curiosity_mapper import run_config
    from curiosity_mapper.run_config import RunConfig

    sets = list(args.set_)
    sets += [f"run.{k}={v}" for k, v in namespace_values(RunConfig, args).items()]
    sets += [f"{key}={getattr(args, d)}" for d, key in TRAIN_SHORTCUTS.items() if hasattr(args, d)]
    return run_config.resolve(args.config, sets)


def _add_reproduce(p) -> None:
    from curiosity_mapper.reproduce import Plan

    add_arguments(p, Plan)
    add_json(p)
    p.set_defaults(handler=_run_reproduce)


def _run_train(args) -> None:
    cfg = resolve_train(args)
    if args.serial:
        from curiosity_mapper.serial import train_serial

        result = train_serial(cfg)
    else:
        from curiosity_mapper.launch import train_local

        result = train_local(cfg)
    emit(result, args.json)
    failed = {n: c for n, c in result.get("exit_codes", {}).items() if c not in (0, None)}
    if failed:
        raise RunFailed(f"roles failed: {failed} (logs in {cfg.run.out}/logs)")


def _run_reproduce(args) -> None:
    from curiosity_mapper.reproduce import Plan, reproduce

    emit(reproduce(from_namespace(Plan, args), log=log), args.json)


def _add_config(p) -> None:
    sub = p.add_subparsers(dest="config_command", required=True, metavar="ACTION")
    listing = sub.add_parser("list", help="the named configurations, with what each is for")
    add_json(listing)
    show = sub.add_parser("show", help="print a configuration resolved (every field)")
    show.add_argument("name", metavar="NAME_OR_PATH", help="a name from `config list`, or a file")
    _add_set(show, "an override, as train takes it (repeatable)")
    add_json(show)
    p.set_defaults(handler=_run_config)


def _run_config(args) -> None:
    from curiosity_mapper import explorer_train, run_config
    from curiosity_mapper.common.config import to_dict

    if args.config_command == "list":
        rows = {name: run_config.resolve(name).description for name in run_config.available()}
        explorer = {n: explorer_train.resolve(n)[0].description for n in explorer_train.available()}
        if args.json:
            print(json.dumps({"configs": rows, "explorer_configs": explorer}), flush=True)
            return
        for heading, named in ((None, rows), ("for train-explorer (configs/explorer/):", explorer)):
            if heading:
                print(heading)
            for name, text in named.items():
                print(f"{name:<20} {textwrap.shorten(text, 100, placeholder=' ...')}")
        return
    if args.name not in run_config.available() and _is_explorer_config(args.name):
        cfg, name = explorer_train.resolve(args.name, args.set_)
        as_dict, as_toml = to_dict(cfg), explorer_train.as_toml(cfg, name)
    else:
        cfg = run_config.resolve(args.name, args.set_)
        as_dict, as_toml = run_config.as_dict(cfg), run_config.as_toml(cfg)
    if args.json:
        print(json.dumps(as_dict), flush=True)
    else:
        print(as_toml, end="")


def _is_explorer_config(name_or_path: str) -> bool:
    """An explorer configuration's name, or a file of one (its sections are
    train-explorer's: data, model, rule, validation, run)."""
    from curiosity_mapper import explorer_train
    from curiosity_mapper.common.config import read_toml

    if name_or_path in explorer_train.available():
        return True
    path = Path(name_or_path)
    if path.suffix != ".toml" or not path.is_file():
        return False
    sections = set(read_toml(path))
    return {"model", "rule"} <= sections and "learner" not in sections


def _add_set(p, help: str) -> None:
    p.add_argument(
        "--set", dest="set_", metavar="KEY=VALUE", action="append", default=[], help=help
    )


def _add_train_explorer(p) -> None:
    from curiosity_mapper.explorer_train import available

    p.add_argument(
        "--config",
        default="explorer-rbpf",  # the shipped explorer's
        help=f"a configuration in configs/explorer/ ({', '.join(available())}) or a file",
    )
    p.add_argument("--out", help="run folder (default: the configuration's run.out)")
    p.add_argument("--seed", type=int, help="the run's seed (its flats, initial weights, order)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument(
        "--actors", type=int, help="local explorer-actor processes collecting (0: remote only)"
    )
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="where remote explorer-actors --connect, e.g. tcp/0.0.0.0:7450 (repeatable)",
    )
    p.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="join this router instead; collectors --connect it too (repeatable)",
    )
    p.add_argument("--namespace", help="the collection's key prefix (default: cm)")
    p.add_argument(
        "--zenoh-config", metavar="FILE", help="the learner's zenoh json5 (a router's login)"
    )
    p.add_argument(
        "--actor-zenoh-config", metavar="FILE", help="the local collectors' zenoh json5 (login)"
    )
    _add_set(p, "override a key of the configuration (data.flats=20; repeatable)")
    add_json(p)
    p.set_defaults(handler=_run_train_explorer)


def _run_train_explorer(args) -> None:
    from curiosity_mapper.explorer_train import resolve, train_explorer

    sets = list(args.set_)
    if args.out:
        sets.append(f"run.out={args.out}")
    if args.seed is not None:
        sets.append(f"run.seed={args.seed}")
    if args.resume:
        sets.append("run.resume=true")
    if args.actors is not None:
        sets.append(f"run.actors={args.actors}")
    for key, value in (
        ("listen", ",".join(args.listen or [])),
        ("connect", ",".join(args.connect or [])),
        ("namespace", args.namespace),
        ("zenoh_config", args.zenoh_config),
        ("actor_zenoh_config", args.actor_zenoh_config),
    ):
        if value:
            sets.append(f"run.{key}={value}")
    cfg, name = resolve(args.config, sets)
    emit(train_explorer(cfg, name, log), args.json)
