"""The roles, each on its own: ``router``, ``slam``, ``learner``, ``actor``, ``serve``."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from curiosity_mapper.cli.base import CheckingParser, add_json, emit
from curiosity_mapper.common.config import add_arguments, from_namespace
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.transport import add_zenoh_arguments, options_from_args

# How each role's config becomes flags: the actor's env fields read as the
# actor's own (--world, not --env.world); the knobs under ``hide`` have no flag
# (a configuration file or --set reaches every one of them), so --help lists
# what people change.
ROLE_FLAGS: dict[str, dict] = {
    "actor": {
        "flatten": ("env",),
        "hide": (
            "ack_timeout",
            "noise.theta",
            "noise.mu",
            "noise.dt",
            "noise.param_delta",
            "noise.param_sigma",
            "noise.param_adapt_every",
            "noise.param_adapt_factor",
            "noise.param_states",
            "guide.patience",
            "guide.min_gain",
            "guide.handback_gain",
            "guide.duration",
            "env.frontier_cap",
            "env.map_crop_cell",
            "env.sim",
            "env.rewards",
        ),
    },
    "learner": {
        "hide": (
            "frontier_sectors",
            "frontier_field",
            "map_crop",
            "map_crop_cell",
            "frontier_clearance",
            "max_range",
            "replay.spi_tolerance",
            "replay.max_ack_delay",
        ),
    },
    "slam": {"hide": ()},
}


def _hidden_epilog(p: argparse.ArgumentParser, role: str) -> None:
    """Say in ``--help`` which settings have no flag, and how to reach them."""
    import dataclasses as dc

    from curiosity_mapper.common.config import field_at

    cls, names = _role_class(role), []
    for key in ROLE_FLAGS[role]["hide"]:
        _, kind = field_at(cls, key)
        names.append(key + (".*" if dc.is_dataclass(kind) else ""))
    if names:
        p.epilog = (
            f"Settings without a flag here, set in a configuration file ([{role}] table) or with "
            f"--set KEY=VALUE: {', '.join(names)}. `curiosity-mapper config show paper` "
            "prints every setting with its value."
        )


def add_commands(commands) -> None:
    def role(add, handler):
        def adder(p: argparse.ArgumentParser) -> None:
            add(p)
            p.set_defaults(handler=handler)

        return adder

    commands.add(
        "router",
        "a Zenoh router (python, router mode) for multi-host runs",
        role(add_zenoh_arguments, _run_router),
    )
    commands.add(
        "slam",
        "run the RBPF SLAM service (one process, many sessions)",
        role(add_slam_arguments, _run_slam),
    )
    commands.add(
        "learner",
        "the DDPG learner process (replay, updates, weights)",
        role(add_learner_arguments, _run_learner),
    )
    commands.add(
        "actor",
        "one actor process: a simulated apartment streaming experience",
        role(add_actor_arguments, _run_actor),
    )
    commands.add(
        "explorer-actor",
        "one collector of the learned explorer's training data (train-explorer's actor)",
        role(_add_explorer_actor, _run_explorer_actor),
    )
    commands.add(
        "serve",
        "serve a policy over Zenoh and HTTP (POST /act)",
        role(add_serve_arguments, _run_serve),
    )


def add_config_arguments(p: argparse.ArgumentParser, section: str = "") -> None:
    """``--config NAME_OR_PATH`` and ``--set KEY=VALUE``: a named configuration
    (its ``[section]`` table for a role) and typed overrides by dotted key."""
    group = p.add_argument_group("configuration")
    where = f"its [{section}] table; " if section else ""
    group.add_argument(
        "--config",
        metavar="NAME_OR_PATH",
        default=None,
        help=f"a configuration from configs/ or a TOML file ({where}`config list` names them)",
    )
    group.add_argument(
        "--set",
        dest="set_",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="change one setting by its dotted key (repeatable; e.g. ddpg.hidden=64): every "
        "setting has one, also those without a flag here (`config show NAME` lists them)",
    )


def add_serve_arguments(p: argparse.ArgumentParser) -> None:
    from curiosity_mapper.serve import ServeConfig

    add_zenoh_arguments(p)
    add_arguments(p, ServeConfig)


def add_slam_arguments(p: argparse.ArgumentParser) -> None:
    from curiosity_mapper.slam_service.sessions import SlamServiceConfig

    add_zenoh_arguments(p)
    add_config_arguments(p, "slam")
    add_arguments(p, SlamServiceConfig, **ROLE_FLAGS["slam"])
    _hidden_epilog(p, "slam")


def add_learner_arguments(p: argparse.ArgumentParser) -> None:
    from curiosity_mapper.learner.learner import LearnerConfig

    add_zenoh_arguments(p)
    add_config_arguments(p, "learner")
    add_arguments(p, LearnerConfig, **ROLE_FLAGS["learner"])
    _hidden_epilog(p, "learner")


def add_actor_arguments(p: argparse.ArgumentParser) -> None:
    from curiosity_mapper.actors.actor import ActorConfig

    add_zenoh_arguments(p)
    add_config_arguments(p, "actor")
    add_arguments(p, ActorConfig, aliases={"actor_id": "--id"}, **ROLE_FLAGS["actor"])
    _hidden_epilog(p, "actor")


def _role_class(role: str) -> type:
    from curiosity_mapper.actors.actor import ActorConfig
    from curiosity_mapper.learner.learner import LearnerConfig
    from curiosity_mapper.slam_service.sessions import SlamServiceConfig

    return {"actor": ActorConfig, "learner": LearnerConfig, "slam": SlamServiceConfig}[role]


def role_config(role: str, args: argparse.Namespace):
    """(the role's config, the whole resolved configuration or None) from
    ``--config``, then ``--set``, then the role's own flags."""
    from curiosity_mapper import run_config
    from curiosity_mapper.common.config import apply_sets, to_dict

    cls = _role_class(role)
    whole = run_config.resolve(args.config) if args.config else None
    base = to_dict(getattr(whole, role)) if whole else {}
    sets = [s.removeprefix(f"{role}.") for s in args.set_]
    try:
        base = apply_sets(cls, base, sets)
        flatten = {"flatten": ROLE_FLAGS[role]["flatten"]} if "flatten" in ROLE_FLAGS[role] else {}
        cfg = from_namespace(cls, args, base=base, **flatten)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{role}: {exc}") from exc
    if whole is not None:  # the role's section as it runs, flags included
        whole = dataclasses.replace(whole, **{role: cfg})
    return cfg, whole


def parse_role(role: str, argv: list[str]):
    """(config, zenoh options) that ``role`` builds from ``argv``, or
    :class:`ConfigError` naming the bad flag: nothing is started."""
    adders = {
        "actor": add_actor_arguments,
        "learner": add_learner_arguments,
        "slam": add_slam_arguments,
    }
    parser = CheckingParser(prog=f"curiosity-mapper {role}", add_help=False)
    adders[role](parser)
    args = parser.parse_args(argv)
    cfg, _ = role_config(role, args)
    return cfg, options_from_args(args)


def _run_router(args) -> None:
    from curiosity_mapper.router import main as router_main

    router_main(options_from_args(args))


def _run_slam(args) -> None:
    from curiosity_mapper.slam_service.service import main as slam_main

    slam_main(role_config("slam", args)[0], options_from_args(args))


def _run_learner(args) -> None:
    from curiosity_mapper.learner.service import main as learner_main
    from curiosity_mapper.run_config import provenance

    cfg, whole = role_config("learner", args)
    learner_main(cfg, options_from_args(args), provenance(whole, cfg))


def _run_actor(args) -> None:
    from curiosity_mapper.actors.actor import main as actor_main
    from curiosity_mapper.wiring import actor_pose_source

    actor_main(role_config("actor", args)[0], options_from_args(args), actor_pose_source)


def _add_explorer_actor(p: argparse.ArgumentParser) -> None:
    add_zenoh_arguments(p)
    p.add_argument(
        "--id", dest="actor_id", default="", help="this collector's id (default: host-pid)"
    )
    p.add_argument(
        "--patience",
        type=float,
        default=120.0,
        help="seconds without an answer from the learner before giving up",
    )
    add_json(p)


def _run_explorer_actor(args) -> None:
    import os

    from curiosity_mapper.actors.explorer_collector import run_collector
    from curiosity_mapper.common.keys import check_id
    from curiosity_mapper.common.presence import host_name
    from curiosity_mapper.common.process import run_role

    ident = check_id(args.actor_id or f"collector-{host_name()}-{os.getpid()}", "actor id")
    if args.patience <= 0:
        raise ConfigError("--patience must be > 0")
    from curiosity_mapper.wiring import in_process_pose_source

    zopts = options_from_args(args)
    done = run_role(
        lambda stop: run_collector(zopts, ident, stop, args.patience, in_process_pose_source)
    )
    emit({"actor": ident, **done}, args.json)


def _run_serve(args) -> None:
    from curiosity_mapper.serve import ServeConfig
    from curiosity_mapper.serve import main as serve_main

    cfg = from_namespace(ServeConfig, args)
    if cfg.checkpoint and not Path(cfg.checkpoint).is_file():
        raise ConfigError(f"no such policy file: {cfg.checkpoint}")
    serve_main(cfg, options_from_args(args))
