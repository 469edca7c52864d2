"""Typed configs whose field docstrings become ``--help``.

Each role has one dataclass config. A field is declared with :func:`param`,
which carries its one-line help; :func:`add_arguments` turns a dataclass into
argparse flags and :func:`from_namespace` builds the dataclass back, so the
CLI and the code can never disagree about defaults.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from typing import Any, TypeVar

T = TypeVar("T")


def param(default: Any, help: str, **kwargs: Any) -> Any:
    """A dataclass field with a help line. Options: ``choices``; ``sep`` (a list
    given as one separated flag, ``--variants a,b``, instead of a repeatable
    one); ``flag`` (the flag's name when it is not the field's, e.g.
    ``--zenoh-config`` for ``config_file``); ``metavar``."""
    metadata = {"help": help}
    for key in ("choices", "sep", "flag", "metavar"):
        if key in kwargs:
            metadata[key] = kwargs.pop(key)
    if isinstance(default, (list, dict, set)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata, **kwargs)


def _flag(prefix: str, name: str) -> str:
    return "--" + (prefix + name).replace("_", "-")


def add_arguments(
    parser: argparse.ArgumentParser,
    cls: type,
    prefix: str = "",
    flatten: tuple[str, ...] = (),
    aliases: dict[str, str] | None = None,
) -> None:
    """Add one flag per scalar field of dataclass ``cls``; nested dataclasses get
    a prefix unless named in ``flatten``; ``aliases`` maps field -> extra flag."""
    hints = typing.get_type_hints(cls)
    group = parser.add_argument_group(cls.__name__)
    aliases = aliases or {}
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            nested = prefix if f.name in flatten else f"{prefix}{f.name}."
            add_arguments(parser, kind, prefix=nested)
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        help_text = f.metadata.get("help", "").replace("%", "%%")
        primary = f.metadata.get("flag") or _flag(prefix, f.name)
        flags = [primary] + ([aliases[f.name]] if f.name in aliases else [])
        dest = (prefix + f.name).replace(".", "__")
        if kind is bool:
            # argparse reads any "--no-..." of a BooleanOptionalAction as False:
            # a field named no_<x> is a plain switch instead.
            negative = primary.startswith("--no-")
            group.add_argument(
                *flags,
                dest=dest,
                action="store_true" if negative else argparse.BooleanOptionalAction,
                default=argparse.SUPPRESS,
                help=f"{help_text} (default: {default})",
            )
            continue
        base = typing.get_origin(kind) or kind
        if base in (typing.Union, getattr(__import__("types"), "UnionType", None)):
            args = [a for a in typing.get_args(kind) if a is not type(None)]
            base = args[0]
        if base is list and f.metadata.get("sep"):
            sep = f.metadata["sep"]
            group.add_argument(
                *flags,
                dest=dest,
                default=argparse.SUPPRESS,
                metavar=f"A{sep}B",
                type=lambda text, sep=sep: [t for t in text.split(sep) if t],
                help=f"{help_text} (default: {sep.join(map(str, default))})",
            )
            continue
        if base is list:
            group.add_argument(
                *flags,
                dest=dest,
                action="append",
                default=argparse.SUPPRESS,
                metavar=f.metadata.get("metavar"),
                help=f"{help_text} (repeatable; default: {default})",
            )
            continue
        group.add_argument(
            *flags,
            dest=dest,
            type=base if base in (int, float, str) else str,
            choices=f.metadata.get("choices"),
            default=argparse.SUPPRESS,
            metavar=None
            if f.metadata.get("choices")
            else f.metadata.get("metavar", f.name.upper()),
            help=help_text + ("" if default in ("", None) else f" (default: {default})"),
        )


def from_namespace(
    cls: type[T],
    ns: argparse.Namespace,
    prefix: str = "",
    flatten: tuple[str, ...] = (),
    **overrides: Any,
) -> T:
    """Build ``cls`` from parsed flags; unspecified flags keep the dataclass defaults."""
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            nested = prefix if f.name in flatten else f"{prefix}{f.name}."
            values[f.name] = from_namespace(kind, ns, prefix=nested)
            continue
        dest = (prefix + f.name).replace(".", "__")
        if hasattr(ns, dest):
            values[f.name] = getattr(ns, dest)
    values.update(overrides)
    return cls(**values)


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain nested dict of a config (for JSON/checkpoint metadata)."""
    return dataclasses.asdict(cfg)


def from_dict(cls: type[T], data: dict[str, Any]) -> T:
    """Inverse of :func:`to_dict`; unknown keys are an error, missing keys keep defaults."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown config keys {sorted(unknown)}")
    values: dict[str, Any] = {}
    for key, value in data.items():
        kind = hints[key]
        values[key] = from_dict(kind, value) if dataclasses.is_dataclass(kind) else value
    return cls(**values)
