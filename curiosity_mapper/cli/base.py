"""What every subcommand shares: the subprocess form of the console script,
output in the contract's shape, flags that parse without ending the process."""

from __future__ import annotations

import argparse
import json
import sys

from curiosity_mapper.common.errors import ConfigError


def cli_argv(*args: str) -> list[str]:
    """The console script as a subprocess command (``python -m curiosity_mapper``)."""
    return [sys.executable, "-m", "curiosity_mapper", *args]


def emit(result: dict, as_json: bool) -> None:
    """``--json``: exactly one JSON object as the last line; else ``key  value``
    lines (:func:`text_lines`)."""
    if as_json:
        print(json.dumps(result), flush=True)
    else:
        for line in text_lines(result):
            print(line)


def text_lines(result: dict) -> list[str]:
    """``key  value`` lines, keys aligned: a nested dict's keys joined by dots
    (``policies.explorer.mean_ms``), a list of dicts one line per item
    (``runs[0]  policy=explorer world=env2 ...``), another list comma-joined."""
    rows: list[tuple[str, str]] = []

    def walk(prefix: str, value) -> None:
        if isinstance(value, dict) and value:
            for key, item in value.items():
                walk(f"{prefix}.{key}" if prefix else str(key), item)
        elif isinstance(value, list | tuple) and value and all(isinstance(v, dict) for v in value):
            for i, item in enumerate(value):
                rows.append((f"{prefix}[{i}]", " ".join(f"{k}={flat(v)}" for k, v in item.items())))
        elif isinstance(value, list | tuple):
            rows.append((prefix, ", ".join(str(v) for v in value) or "[]"))
        else:
            rows.append((prefix, str(value)))

    def flat(value) -> str:  # a nested value inside one line: compact JSON
        if isinstance(value, dict | list | tuple):
            return json.dumps(value, separators=(",", ":"), default=str)
        return str(value)

    walk("", result)
    width = max((len(k) for k, _ in rows), default=0)
    return [f"{key:<{width}}  {value}" for key, value in rows]


class Commands:
    """The console script's subcommands, each registered by name and help with
    the function that adds its arguments. Only the command being run gets
    its arguments built: those functions import the configs, and with them
    torch or numba (seconds), which ``monitor`` or ``router`` never need."""

    def __init__(self, sub, selected: str | None) -> None:
        self.sub, self.selected = sub, selected

    def add(self, name: str, help: str, adder) -> None:
        p = self.sub.add_parser(name, help=help)
        if self.selected is None or self.selected == name:
            adder(p)


def log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def add_run_grid(p: argparse.ArgumentParser, runs: int) -> None:
    """``--starts K`` x ``--runs R`` per world and ``--poses``: what evaluate and
    compare run each policy on."""
    p.add_argument(
        "--starts",
        type=int,
        default=4,
        help="the first K starts of each world (default: %(default)s)",
    )
    p.add_argument("--runs", type=int, default=runs, help="runs per start (default: %(default)s)")
    p.add_argument(
        "--poses",
        default="rbpf",
        choices=["rbpf", "truth"],
        help="the RBPF in the loop (the test protocol, the default) or known poses",
    )


def add_json(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object last")


class CheckingParser(argparse.ArgumentParser):
    """A parser whose errors raise :class:`ConfigError` instead of exiting:
    the launchers check every role's flags this way before starting any."""

    def error(self, message: str):
        raise ConfigError(f"{self.prog}: {message}")
