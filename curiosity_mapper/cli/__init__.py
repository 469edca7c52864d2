"""``curiosity-mapper``: one console script, one subcommand per role or task.

The subcommands are grouped by module: ``roles`` (router, slam, learner,
actor, serve), ``train`` (train, reproduce), ``evaluation`` (evaluate, probe,
demo), ``compare``, ``bench``, ``tools`` (worlds, monitor), ``ros2`` (sim, slam,
explore as ROS 2 nodes). Commands that report figures
take ``--json`` and then print exactly one JSON object as the last line of
standard output; progress goes to standard error. Library code raises typed
errors (``common/errors.py``); only :func:`main` turns them into a message
and an exit code, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import sys

from curiosity_mapper.cli import bench, compare, evaluation, policy, roles, ros2, tools, train
from curiosity_mapper.cli.base import Commands
from curiosity_mapper.common.errors import CuriosityMapperError

TRACEBACK_ENV = "CURIOSITY_MAPPER_TRACEBACK"


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """Every subcommand by name and help; the arguments of ``command`` only
    (None: of every command)."""
    parser = argparse.ArgumentParser(
        prog="curiosity-mapper",
        description="Curiosity-driven RL exploration of unknown apartments with RBPF SLAM.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    commands = Commands(sub, command)
    for group in (evaluation, compare, bench, roles, train, policy, tools, ros2):
        group.add_commands(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    # The first word that is not an option names the command ("" for none:
    # the top-level help and its error list names only).
    command = next((a for a in argv if not a.startswith("-")), "")
    args = build_parser(command).parse_args(argv)
    where = f"curiosity-mapper {args.command}"
    try:
        args.handler(args)
    except CuriosityMapperError as exc:
        print(f"{where}: {exc}", file=sys.stderr)
        return exc.exit_code
    except (ValueError, FileNotFoundError) as exc:  # bad input found below the typed errors
        if os.environ.get(TRACEBACK_ENV):
            raise
        print(f"{where}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
