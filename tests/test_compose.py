"""Every role command in ``deploy/compose.yaml`` is one the CLI takes: its
flags parse (no Docker needed; a typo in a flag would only show in a
container's log)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import yaml

from curiosity_mapper.cli import build_parser

COMPOSE = Path(__file__).resolve().parent.parent / "deploy" / "compose.yaml"
SERVICES = yaml.safe_load(COMPOSE.read_text())["services"]


def _argv(service: dict) -> list[str]:
    """The curiosity-mapper arguments a service runs; a shell substitution
    (``$$(...)``) stands for the flag it echoes, or for one word (a hostname)."""
    if "command" in service:
        return list(service["command"])
    script = service["entrypoint"][-1]
    assert service["entrypoint"][:2] == ["sh", "-c"] and script.startswith("exec curiosity-mapper ")

    def word(m: re.Match) -> str:
        echoed = re.search(r"echo (--[\w-]+)", m.group(0))
        return echoed.group(1) if echoed else "host0"

    return shlex.split(re.sub(r"\$\$\([^)]*\)", word, script))[2:]


@pytest.mark.parametrize("name", sorted(SERVICES))
def test_every_services_command_parses(name):
    argv = _argv(SERVICES[name])
    args = build_parser(argv[0]).parse_args(argv)
    assert args.command == argv[0] and callable(args.handler)


def test_the_explorer_services_are_a_pair_on_one_endpoint():
    learner, actor = SERVICES["explorer-learner"], SERVICES["explorer-actor"]
    assert learner["profiles"] == actor["profiles"] == ["explorer"]
    listen = _argv(learner)[_argv(learner).index("--listen") + 1]
    connect = _argv(actor)[_argv(actor).index("--connect") + 1]
    assert listen.rsplit(":", 1)[1] == connect.rsplit(":", 1)[1]
    assert connect.split("/")[1].startswith("explorer-learner:")
