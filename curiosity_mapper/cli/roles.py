"""The roles, each on its own: ``router``, ``slam``, ``learner``, ``actor``, ``serve``."""

from __future__ import annotations

import argparse
from pathlib import Path

from curiosity_mapper.cli.base import CheckingParser
from curiosity_mapper.common.config import add_arguments, from_namespace
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.transport import add_zenoh_arguments, options_from_args

ACTOR_FLAGS = {"flatten": ("env",)}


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
        "serve",
        "serve a policy over Zenoh and HTTP (POST /act)",
        role(add_serve_arguments, _run_serve),
    )


def add_serve_arguments(p: argparse.ArgumentParser) -> None:
    from curiosity_mapper.serve import ServeConfig

    add_zenoh_arguments(p)
    add_arguments(p, ServeConfig)


def add_slam_arguments(p: argparse.ArgumentParser) -> None:
    from curiosity_mapper.slam_service.sessions import SlamServiceConfig

    add_zenoh_arguments(p)
    add_arguments(p, SlamServiceConfig)


def add_learner_arguments(p: argparse.ArgumentParser) -> None:
    from curiosity_mapper.learner.learner import LearnerConfig

    add_zenoh_arguments(p)
    add_arguments(p, LearnerConfig)


def add_actor_arguments(p: argparse.ArgumentParser) -> None:
    from curiosity_mapper.actors.actor import ActorConfig

    add_zenoh_arguments(p)
    add_arguments(p, ActorConfig, aliases={"actor_id": "--id"}, **ACTOR_FLAGS)


def parse_role(role: str, argv: list[str]):
    """(config, zenoh options) that ``role`` builds from ``argv``, or
    :class:`ConfigError` naming the bad flag: nothing is started."""
    from curiosity_mapper.actors.actor import ActorConfig
    from curiosity_mapper.learner.learner import LearnerConfig
    from curiosity_mapper.slam_service.sessions import SlamServiceConfig

    adders = {
        "actor": (add_actor_arguments, ActorConfig, ACTOR_FLAGS),
        "learner": (add_learner_arguments, LearnerConfig, {}),
        "slam": (add_slam_arguments, SlamServiceConfig, {}),
    }
    add, cls, flags = adders[role]
    parser = CheckingParser(prog=f"curiosity-mapper {role}", add_help=False)
    add(parser)
    args = parser.parse_args(argv)
    try:
        return from_namespace(cls, args, **flags), options_from_args(args)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{role}: {exc}") from exc


def _run_router(args) -> None:
    from curiosity_mapper.router import main as router_main

    router_main(options_from_args(args))


def _run_slam(args) -> None:
    from curiosity_mapper.slam_service.service import main as slam_main
    from curiosity_mapper.slam_service.sessions import SlamServiceConfig

    slam_main(from_namespace(SlamServiceConfig, args), options_from_args(args))


def _run_learner(args) -> None:
    from curiosity_mapper.learner.learner import LearnerConfig
    from curiosity_mapper.learner.service import main as learner_main

    learner_main(from_namespace(LearnerConfig, args), options_from_args(args))


def _run_actor(args) -> None:
    from curiosity_mapper.actors.actor import ActorConfig
    from curiosity_mapper.actors.actor import main as actor_main
    from curiosity_mapper.wiring import actor_pose_source

    cfg = from_namespace(ActorConfig, args, **ACTOR_FLAGS)
    actor_main(cfg, options_from_args(args), actor_pose_source)


def _run_serve(args) -> None:
    from curiosity_mapper.serve import ServeConfig
    from curiosity_mapper.serve import main as serve_main

    cfg = from_namespace(ServeConfig, args)
    if cfg.checkpoint and not Path(cfg.checkpoint).is_file():
        raise ConfigError(f"no such policy file: {cfg.checkpoint}")
    serve_main(cfg, options_from_args(args))
