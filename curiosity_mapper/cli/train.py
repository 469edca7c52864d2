"""``train`` (every role on this machine: ``--local`` over Zenoh, ``--serial``
in one process) and ``reproduce`` (the paper's protocol end to end)."""

from __future__ import annotations

from curiosity_mapper.cli.base import add_json, emit, log
from curiosity_mapper.common.config import add_arguments, from_namespace
from curiosity_mapper.common.errors import RunFailed


def add_commands(commands) -> None:
    commands.add("train", "train: SLAM service, learner and actors on this machine", _add_train)
    commands.add(
        "reproduce", "the paper's protocol: train variants, evaluate, RESULTS.md", _add_reproduce
    )


def _add_train(p) -> None:
    from curiosity_mapper.launch import LocalRun

    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument(
        "--local", action="store_true", help="every role its own process, over Zenoh on loopback"
    )
    mode.add_argument(
        "--serial",
        action="store_true",
        help="every role in this one process, no Zenoh (tests, debugging)",
    )
    add_arguments(p, LocalRun)
    add_json(p)
    p.set_defaults(handler=_run_train)


def _add_reproduce(p) -> None:
    from curiosity_mapper.reproduce import Plan

    add_arguments(p, Plan)
    add_json(p)
    p.set_defaults(handler=_run_reproduce)


def _run_train(args) -> None:
    from curiosity_mapper.launch import LocalRun

    run = from_namespace(LocalRun, args)
    if args.serial:
        from curiosity_mapper.serial import train_serial

        result = train_serial(run)
    else:
        from curiosity_mapper.launch import train_local

        result = train_local(run)
    emit(result, args.json)
    failed = {n: c for n, c in result.get("exit_codes", {}).items() if c not in (0, None)}
    if failed:
        raise RunFailed(f"roles failed: {failed} (logs in {run.out}/logs)")


def _run_reproduce(args) -> None:
    from curiosity_mapper.reproduce import Plan, reproduce

    emit(reproduce(from_namespace(Plan, args), log=log), args.json)
