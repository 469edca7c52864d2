"""Worlds by name: the built-in flats, procedural ones, map_server files.

Above both the file format (``world.py``) and the generator
(``apartments.py``), so neither depends on the other's user.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from curiosity_mapper.common.apartments import generate_apartment
from curiosity_mapper.common.world import BUILTIN_DIR, BUILTIN_WORLDS, World, WorldError, load_world


def resolve_world(spec: str | Path | World, rng: np.random.Generator | None = None) -> World:
    """``env1``/``env2``/``env3``, a YAML path, ``procedural[:SEED]`` or a World."""
    if isinstance(spec, World):
        return spec
    text = str(spec)
    if text in BUILTIN_WORLDS:
        return load_world(BUILTIN_DIR / f"{text}.yaml")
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
        f"unknown world '{text}': use one of {', '.join(BUILTIN_WORLDS)}, "
        "procedural[:SEED] or a path to a map_server YAML file"
    )
