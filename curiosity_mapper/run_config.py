"""Named training configurations: ``configs/<name>.toml``, resolved.

A training run is one :class:`TrainConfig`: the run's own settings
(:class:`RunConfig`) and one section per role, each the role's own config
dataclass. A file under ``configs/`` (or any path) holds the fields that
differ from the defaults, as nested TOML tables, and may name another
configuration to start from (``extends = "general-curiosity"``).

Resolution, later wins: the dataclass defaults, the ``extends`` chain, the
file, then ``--set KEY=VALUE`` overrides, then explicit flags. The resolved
configuration is what a run writes into its folder (``config.toml``) and
what the learner embeds in every checkpoint and policy file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from curiosity_mapper.actors.actor import ActorConfig
from curiosity_mapper.common.config import (
    apply_sets,
    deep_merge,
    from_dict,
    param,
    read_toml,
    resolve_key,
    schema_keys,
    to_dict,
    to_toml,
)
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.runs import code_version
from curiosity_mapper.learner.learner import LearnerConfig
from curiosity_mapper.slam_service.sessions import SlamServiceConfig

ROLES = ("actor", "learner", "slam")
DEFAULTS = "defaults"  # the name of a run started from no file: the dataclass defaults


def config_dirs() -> list[Path]:
    """Where named configurations are looked up: the repository's ``configs/``
    (an editable install, a checkout) and the installed copy."""
    here = Path(__file__).resolve().parent
    return [d for d in (here.parent / "configs", here / "configs") if d.is_dir()]


@dataclass
class RunConfig:
    """The run: processes, budget, seed and where it is written."""

    actors: int = param(2, "actor processes")
    episodes: int = param(0, "stop after N episodes in all (give this or --steps)")
    steps: int = param(0, "stop after N env steps in all (give this or --episodes)")
    seed: int = param(
        0,
        "seed of the learner and (x1000 + i) of actor i; a resumed run's k-th sitting adds "
        "k x 1e6 to the actors' seeds, so it draws new flats, starts and noise",
    )
    out: Path = param(Path("runs/train"), "run folder: config, checkpoints, curves, logs")
    namespace: str = param("", "key prefix (empty: local<port>)")
    port: int = param(0, "the router's loopback port (0: a free one)")
    resume: bool = param(False, "the learner continues the run in --out")
    quiet: bool = param(False, "no progress line")

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        if self.actors < 1:
            raise ConfigError("run.actors must be >= 1")
        if min(self.episodes, self.steps) < 0:
            raise ConfigError("run.episodes and run.steps must be >= 0")

    def check_budget(self) -> None:
        """A run needs exactly one budget (a file may leave it to the command line)."""
        if (self.episodes > 0) == (self.steps > 0):
            raise ConfigError(
                "give exactly one of --episodes N or --steps N (N >= 1) "
                f"(now: episodes {self.episodes}, steps {self.steps})"
            )
        # The budget is split over the actors, and an actor's share of 0 would
        # read as no limit: that actor would run until stopped.
        kind, budget = ("episodes", self.episodes) if self.episodes else ("steps", self.steps)
        if budget < self.actors:
            raise ConfigError(
                f"--{kind} {budget} is fewer than the {self.actors} actors it is shared by: "
                f"give --{kind} {self.actors} or more, or --actors {budget}"
            )


@dataclass
class TrainConfig:
    """A whole training run: the run's settings and every role's config."""

    name: str = param(DEFAULTS, "the configuration's name (its file under configs/)")
    description: str = param("", "what the configuration is for, in a sentence")
    run: RunConfig = field(default_factory=RunConfig)
    actor: ActorConfig = field(default_factory=ActorConfig)
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    slam: SlamServiceConfig = field(default_factory=SlamServiceConfig)


def available() -> list[str]:
    """The named configurations there are."""
    return sorted({p.stem for d in config_dirs() for p in d.glob("*.toml")})


def find(name_or_path: str | Path) -> Path:
    """The file a name or path stands for, or :class:`ConfigError` listing the names."""
    text = str(name_or_path)
    path = Path(text).expanduser()
    if path.suffix == ".toml" or "/" in text:
        if not path.is_file():
            raise ConfigError(f"no such config file: {path}")
        return path
    for d in config_dirs():
        if (d / f"{text}.toml").is_file():
            return d / f"{text}.toml"
    raise ConfigError(f"no configuration named {text!r}; there are: {', '.join(available())}")


def load_raw(name_or_path: str | Path, _seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A configuration file with its ``extends`` chain merged in (nested dict,
    not yet checked against the schema)."""
    path = find(name_or_path).resolve()
    if path in _seen:
        chain = " -> ".join(p.stem for p in (*_seen, path))
        raise ConfigError(f"configuration extends itself: {chain}")
    data = read_toml(path)
    parent = data.pop("extends", None)
    base = {}
    if parent:
        sibling = path.parent / f"{parent}.toml"
        base = load_raw(sibling if sibling.is_file() else parent, (*_seen, path))
        base.pop("description", None)  # a description says what its own file is for
    data.setdefault("name", path.stem)
    return deep_merge(base, data)


def resolve(name_or_path: str | Path | None = None, sets: list[str] = ()) -> TrainConfig:
    """The configuration ``name_or_path`` (None: the defaults) with ``sets`` applied."""
    raw = load_raw(name_or_path) if name_or_path else {"name": DEFAULTS}
    where = f"configuration {raw['name']!r}"
    try:
        return from_dict(TrainConfig, apply_sets(TrainConfig, raw, _budget_sets(list(sets))))
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:  # a role's own checks in __post_init__
        raise ConfigError(f"{where}: {exc}") from None


def _budget_sets(sets: list[str]) -> list[str]:
    """``sets``, plus a zero for the file's other kind of budget when they give
    one kind (episodes or steps): a budget given replaces the file's."""
    keys = schema_keys(TrainConfig)
    named = {resolve_key(keys, s.split("=", 1)[0]) for s in sets if "=" in s}
    for kind, other in (("run.episodes", "run.steps"), ("run.steps", "run.episodes")):
        if kind in named and other not in named:
            sets.append(f"{other}=0")
    return sets


def provenance(whole: TrainConfig | None, learner: LearnerConfig) -> dict[str, Any]:
    """What the learner embeds in its checkpoints and policy files: the
    resolved configuration it was started from (its own section as it ran),
    or only its own section when it was started from flags alone, and the
    code's version."""
    config = as_dict(whole) if whole is not None else {"learner": to_dict(learner)}
    return {"config": config, "code_version": code_version()}


def as_dict(cfg: TrainConfig) -> dict[str, Any]:
    """The resolved configuration as a plain dict (what files embed)."""
    return to_dict(cfg)


def as_toml(cfg: TrainConfig) -> str:
    """The resolved configuration as a TOML file that :func:`resolve` reads back."""
    header = (
        f"{cfg.name}: resolved by curiosity-mapper {code_version()}.\n"
        f"Every field is written; `curiosity-mapper train --config THIS_FILE` reruns it."
    )
    return to_toml(as_dict(cfg), header)


def role_section(data: dict[str, Any], role: str) -> dict[str, Any]:
    """One role's table of a resolved or raw configuration (empty when absent)."""
    if role not in ROLES:
        raise ConfigError(f"unknown role {role!r} (one of {', '.join(ROLES)})")
    return dict(data.get(role) or {})
