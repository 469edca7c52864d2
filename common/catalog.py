"""Worlds by name: the built-in flats, procedural ones, map_server files.

Above both the file format (``world.py``) and the generator
(``apartments.py``), so neither depends on the other's user.

Two generated families: ``procedural:SEED`` (hallway flats, the first
generalisation test) and ``flat:SEED`` (the wider distribution the general
explorers train and are tested on). The ``flat`` seeds are split
three ways, disjoint, so that training, model selection and the reported
figures never share a flat:

- ``flat:test`` seeds 0-99 (reported, but looked at too often to be clean),
  ``flat:validation`` seeds 100-199 (model selection), ``flat:final`` seeds
  500-699 (the final figures: evaluated once per finalist, after the choice
  on validation), ``flat:train`` any seed from 1000 on; seeds 200-499 and
  700-999 are reserved (loadable as ``flat:SEED``, used by nothing here);
- ``flat:train`` as an env's world draws a new training flat at every
  reset; ``flat:test[:N]``, ``flat:validation[:N]`` and ``flat:final[:N]``
  expand (for ``evaluate`` and ``compare``) to their first N flats.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from curiosity_mapper.common.apartments import generate_apartment, generate_flat
from curiosity_mapper.common.world import (
    BUILTIN_DIR,
    BUILTIN_WORLDS,
    REAL_WORLDS,
    World,
    WorldError,
    load_world,
)

SPLITS = {"test": range(0, 100), "validation": range(100, 200), "final": range(500, 700)}
RESERVED_SEEDS = (range(200, 500), range(700, 1000))
TRAIN_SEEDS = range(1000, 1000 + 10**9)


def is_pool(spec) -> bool:
    """True for a world name that stands for a new flat at every reset."""
    return str(spec) == "flat:train"


def split_of(seed: int) -> str:
    """Which split a ``flat`` seed belongs to (test, validation, final, train,
    reserved, none)."""
    for name, seeds in SPLITS.items():
        if seed in seeds:
            return name
    if any(seed in r for r in RESERVED_SEEDS):
        return "reserved"
    return "train" if seed in TRAIN_SEEDS else "none"


def expand_worlds(text: str) -> list[str]:
    """A comma list of world names with ``flat:test[:N]`` / ``flat:validation[:N]``
    expanded to their flats' names."""
    out = []
    for name in (w.strip() for w in text.split(",") if w.strip()):
        parts = name.split(":")
        if parts[0] == "flat" and len(parts) in (2, 3) and parts[1] in SPLITS:
            seeds = SPLITS[parts[1]]
            n = len(seeds)
            if len(parts) == 3:
                try:
                    n = int(parts[2])
                except ValueError:
                    raise WorldError(f"bad world '{name}': expected flat:{parts[1]}:N") from None
                if not 1 <= n <= len(seeds):
                    raise WorldError(f"bad world '{name}': N must be 1..{len(seeds)}")
            out += [f"flat:{s}" for s in seeds[:n]]
        else:
            out.append(name)
    return out


def resolve_world(spec: str | Path | World, rng: np.random.Generator | None = None) -> World:
    """``env1``/``env2``/``env3``, a shipped real map (``REAL_WORLDS``), a YAML
    path, ``procedural[:SEED]``, ``flat:SEED``, ``flat:train`` (a training flat
    drawn with ``rng``) or a World."""
    if isinstance(spec, World):
        return spec
    text = str(spec)
    if text in BUILTIN_WORLDS or text in REAL_WORLDS:
        return load_world(BUILTIN_DIR / f"{text}.yaml")
    if text.startswith("flat:"):
        tail = text.split(":", 1)[1]
        if tail == "train":
            r = rng or np.random.default_rng()
            return generate_flat(int(r.integers(TRAIN_SEEDS.start, TRAIN_SEEDS.stop)))
        try:
            return generate_flat(int(tail))
        except ValueError as exc:
            raise WorldError(
                f"bad world '{text}': expected flat:SEED with an integer, flat:train, or "
                "(for evaluate) flat:validation[:N] / flat:test[:N]"
            ) from exc
    if text == "procedural" or text.startswith("procedural:"):
        if ":" in text:
            try:
                seed = int(text.split(":", 1)[1])
            except ValueError as exc:
                raise WorldError(
                    f"bad world '{text}': expected procedural:SEED with an integer"
                ) from exc
        else:
            seed = int((rng or np.random.default_rng()).integers(2**31))
        return generate_apartment(seed)
    if text.endswith((".yaml", ".yml")) or Path(text).exists():
        return load_world(text)
    raise WorldError(
        f"unknown world '{text}': use one of {', '.join(BUILTIN_WORLDS + REAL_WORLDS)}, "
        "procedural[:SEED], flat:SEED, flat:train or a path to a map_server YAML file"
    )
