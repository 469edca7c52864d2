"""Typed configs: one schema for flags, config files and what gets saved.

Each role has one dataclass config. A field is declared with :func:`param`,
which carries its one-line help; :func:`add_arguments` turns a dataclass into
argparse flags and :func:`from_namespace` builds the dataclass back, so the
CLI and the code can never disagree about defaults.

The same dataclasses read and write TOML files (:func:`read_toml`,
:func:`to_toml`): a file holds any subset of the fields as nested tables,
``--set KEY=VALUE`` changes one field by its dotted key (:func:`apply_sets`,
typed and checked against the schema), and :func:`from_dict` builds the
config back, refusing keys the schema does not have.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import sys
import typing
from pathlib import Path
from typing import Any, TypeVar

import tomli_w

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from curiosity_mapper.common.errors import ConfigError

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


def _hidden(path: str, hide: tuple[str, ...]) -> bool:
    return any(path == h or path.startswith(h + ".") for h in hide)


def _field_default(f: dataclasses.Field) -> Any:
    return f.default if f.default is not dataclasses.MISSING else f.default_factory()


def _scalar_type(kind: Any) -> Any:
    """``int | None`` -> int, ``list[str]`` -> list; other types as they are."""
    base = typing.get_origin(kind) or kind
    if base in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = [a for a in typing.get_args(kind) if a is not type(None)]
        base = typing.get_origin(args[0]) or args[0]
    return base


def add_arguments(
    parser: argparse.ArgumentParser,
    cls: type,
    prefix: str = "",
    flatten: tuple[str, ...] = (),
    aliases: dict[str, str] | None = None,
    hide: tuple[str, ...] = (),
    path: str = "",
) -> None:
    """Add one flag per scalar field of dataclass ``cls``, one ``--help``
    group per nested dataclass (titled by its docstring). Nested dataclasses
    get a flag prefix unless named in ``flatten``; ``aliases`` maps field ->
    extra flag; fields whose dotted key (or a parent's) is in ``hide`` get no
    flag: a config file or ``--set`` still reaches them."""
    hints = typing.get_type_hints(cls)
    doc = (cls.__doc__ or "").strip().splitlines()
    if doc and doc[0].startswith(f"{cls.__name__}("):  # dataclass's own: its signature
        doc = []
    group = parser.add_argument_group(doc[0].rstrip(".") if doc else cls.__name__)
    aliases = aliases or {}
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        key = path + f.name
        if _hidden(key, hide):
            continue
        if dataclasses.is_dataclass(kind):
            nested = prefix if f.name in flatten else f"{prefix}{f.name}."
            add_arguments(parser, kind, prefix=nested, hide=hide, path=key + ".")
            continue
        primary = f.metadata.get("flag") or _flag(prefix, f.name)
        flags = [primary] + ([aliases[f.name]] if f.name in aliases else [])
        _add_flag(group, flags, (prefix + f.name).replace(".", "__"), kind, f)


def _add_flag(group, flags: list[str], dest: str, kind: Any, f: dataclasses.Field) -> None:
    """One field's flag, by its type: a switch, a separated or repeated list,
    or a typed value (defaults suppressed, so a flag not given is absent)."""
    default = _field_default(f)
    help_text = f.metadata.get("help", "").replace("%", "%%")
    base = _scalar_type(kind)
    common = {"dest": dest, "default": argparse.SUPPRESS}
    if kind is bool:
        # argparse reads any "--no-..." of a BooleanOptionalAction as False:
        # a field named no_<x> is a plain switch instead.
        negative = flags[0].startswith("--no-")
        action = "store_true" if negative else argparse.BooleanOptionalAction
        group.add_argument(
            *flags, action=action, help=f"{help_text} (default: {default})", **common
        )
    elif base is list and f.metadata.get("sep"):
        sep = f.metadata["sep"]
        group.add_argument(
            *flags,
            metavar=f"A{sep}B",
            type=lambda text, sep=sep: [t for t in text.split(sep) if t],
            help=f"{help_text} (default: {sep.join(map(str, default))})",
            **common,
        )
    elif base is list:
        group.add_argument(
            *flags,
            action="append",
            metavar=f.metadata.get("metavar"),
            help=f"{help_text} (repeatable; default: {default})",
            **common,
        )
    else:
        choices = f.metadata.get("choices")
        group.add_argument(
            *flags,
            type=base if base in (int, float, str) else str,
            choices=choices,
            metavar=None if choices else f.metadata.get("metavar", f.name.upper()),
            help=help_text + ("" if default in ("", None) else f" (default: {default})"),
            **common,
        )


def field_at(cls: type, key: str) -> tuple[dataclasses.Field, Any]:
    """The dataclass field at dotted ``key`` of ``cls``, and its type."""
    *parents, leaf = key.split(".")
    for name in parents:
        cls = typing.get_type_hints(cls)[name]
    f = next(f for f in dataclasses.fields(cls) if f.name == leaf)
    return f, typing.get_type_hints(cls)[leaf]


def add_key_flags(parser: argparse.ArgumentParser, cls: type, flags: dict[str, str]) -> None:
    """Flags for fields deep in ``cls``: ``--<name>`` (dest ``name``) for each
    ``name -> dotted key``, with the field's own help and choices."""
    group = parser.add_argument_group("shortcuts")
    for name, key in flags.items():
        f, kind = field_at(cls, key)
        group.add_argument(
            _flag("", name),
            dest=name,
            type=_scalar_type(kind),
            choices=f.metadata.get("choices"),
            default=argparse.SUPPRESS,
            metavar=None if f.metadata.get("choices") else name.upper(),
            help=f"{f.metadata.get('help', '')} (sets {key}; default: {_field_default(f)})",
        )


def namespace_values(
    cls: type, ns: argparse.Namespace, prefix: str = "", flatten: tuple[str, ...] = ()
) -> dict[str, Any]:
    """The fields given as flags in ``ns``, as a nested dict (flags left out
    are left out, so they do not mask a config file's values)."""
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            nested = prefix if f.name in flatten else f"{prefix}{f.name}."
            inner = namespace_values(kind, ns, prefix=nested)
            if inner:
                values[f.name] = inner
            continue
        dest = (prefix + f.name).replace(".", "__")
        if hasattr(ns, dest):
            values[f.name] = getattr(ns, dest)
    return values


def from_namespace(
    cls: type[T],
    ns: argparse.Namespace,
    prefix: str = "",
    flatten: tuple[str, ...] = (),
    base: dict[str, Any] | None = None,
    **overrides: Any,
) -> T:
    """Build ``cls`` from parsed flags over ``base`` (a config file's values,
    nested); what neither gives keeps the dataclass defaults."""
    values = deep_merge(base or {}, namespace_values(cls, ns, prefix, flatten))
    values.update(overrides)
    return from_dict(cls, values)


def _plain(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain nested dict of a config (JSON- and TOML-ready: paths as strings)."""
    return _plain(dataclasses.asdict(cfg))


def _coerce(kind: Any, value: Any, key: str) -> Any:
    """``value`` as the field's type: an int where a float is declared is
    fine (TOML writes 0.0 as 0 when a person types it), a wrong kind is not."""
    base = _scalar_type(kind)
    if base is Path:
        return Path(value)
    if base is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if base is list and isinstance(value, tuple):
        return list(value)
    if base in (bool, int, float, str, list) and (
        not isinstance(value, base) or (base is int and isinstance(value, bool))
    ):
        raise ConfigError(f"{key}: expected {base.__name__}, got {value!r}")
    return value


def from_dict(cls: type[T], data: dict[str, Any], path: str = "") -> T:
    """Inverse of :func:`to_dict`; unknown keys are an error that names the
    ones there are, missing keys keep defaults, values are type-checked."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        where = path.rstrip(".") or cls.__name__
        raise ConfigError(f"{where}: unknown keys {unknown} (it has: {', '.join(names)})")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values: dict[str, Any] = {}
    for key, value in data.items():
        kind = hints[key]
        if dataclasses.is_dataclass(kind):
            if not isinstance(value, dict):
                raise ConfigError(f"{path}{key}: expected a table, got {value!r}")
            values[key] = from_dict(kind, value, path=f"{path}{key}.")
            continue
        values[key] = _coerce(kind, value, path + key)
        choices = fields[key].metadata.get("choices")
        if choices and values[key] not in choices:
            allowed = ", ".join(map(str, choices))
            raise ConfigError(f"{path}{key}: invalid choice {value!r} (choose from {allowed})")
    return cls(**values)


def schema_keys(cls: type, path: str = "") -> dict[str, Any]:
    """Every scalar field of ``cls`` by dotted key (``learner.ddpg.hidden``) -> type."""
    hints = typing.get_type_hints(cls)
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            out.update(schema_keys(kind, path + f.name + "."))
        else:
            out[path + f.name] = kind
    return out


def resolve_key(keys: dict[str, Any], key: str) -> str:
    """The full dotted key that ``key`` names: itself, or the one key it ends
    (``ddpg.hidden`` -> ``learner.ddpg.hidden``). Hyphens read as underscores."""
    key = key.strip().replace("-", "_")
    if key in keys:
        return key
    matches = [k for k in keys if k.endswith("." + key)]
    if len(matches) == 1:
        return matches[0]
    if matches:
        raise ConfigError(f"--set {key}: ambiguous, it could be {', '.join(sorted(matches))}")
    last = key.rsplit(".", 1)[-1]
    near = difflib.get_close_matches(key, list(keys), n=5, cutoff=0.6)
    near += [k for k in keys if k.rsplit(".", 1)[-1] == last and k not in near]
    near += difflib.get_close_matches(last, [k.rsplit(".", 1)[-1] for k in keys], n=3)
    near = [k for k in dict.fromkeys(near) if k in keys] or sorted(
        {k.split(".", 1)[0] for k in keys}
    )
    raise ConfigError(f"--set {key}: no such key; did you mean: {', '.join(near[:6])}")


_TRUE, _FALSE = {"true", "1", "yes", "on"}, {"false", "0", "no", "off"}


def parse_value(kind: Any, text: str, key: str) -> Any:
    """``--set`` text as the field's type."""
    base = _scalar_type(kind)
    try:
        if base is bool:
            word = text.strip().lower()
            if word not in _TRUE | _FALSE:
                raise ValueError(text)
            return word in _TRUE
        if base is list:
            return [t.strip() for t in text.split(",") if t.strip()]
        if base in (int, float):
            return base(text)
    except ValueError:
        raise ConfigError(f"--set {key}={text}: expected {base.__name__}") from None
    return text


def apply_sets(cls: type, data: dict[str, Any], sets: list[str]) -> dict[str, Any]:
    """``data`` (nested) with each ``KEY=VALUE`` of ``sets`` written in, typed
    by the schema of ``cls``."""
    keys = schema_keys(cls)
    out = deep_merge(data, {})
    for item in sets:
        if "=" not in item:
            raise ConfigError(f"--set {item}: expected KEY=VALUE")
        raw, text = item.split("=", 1)
        key = resolve_key(keys, raw)
        node = out
        *parents, leaf = key.split(".")
        for name in parents:
            node = node.setdefault(name, {})
        node[leaf] = parse_value(keys[key], text, key)
    return out


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """A new nested dict: ``over``'s values win, tables merge key by key."""
    out = {k: (deep_merge(v, {}) if isinstance(v, dict) else v) for k, v in base.items()}
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = deep_merge(value, {}) if isinstance(value, dict) else value
    return out


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file as a dict, or :class:`ConfigError` naming the file and the fault."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"no such config file: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None


def _drop_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    return value


def to_toml(data: dict[str, Any], header: str = "") -> str:
    """``data`` as TOML (scalars before tables, as TOML needs), with
    ``header`` as leading comment lines."""
    comment = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    return comment + tomli_w.dumps(_drop_none(_plain(data)))
