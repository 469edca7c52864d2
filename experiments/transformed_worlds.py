"""Write env1 shifted, mirrored and transposed as map_server worlds (a study
of what the learned policies use: the same flat at other coordinates, its
mirror image, and its mirror image about the diagonal, where the doors that
env1 has in east-west walls are in north-south ones; env1's four starts are
carried over).

    .venv/bin/python experiments/transformed_worlds.py OUT_DIR
    curiosity-mapper evaluate --policy P --world OUT_DIR/env1_shifted.yaml,... --starts 4
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from curiosity_mapper.common.catalog import resolve_world
from curiosity_mapper.common.robot import wrap_angle
from curiosity_mapper.common.world import World, save_world


def shifted(world: World, dx: float, dy: float) -> World:
    starts = world.starts + np.array([dx, dy, 0.0])
    origin = (world.origin[0] + dx, world.origin[1] + dy)
    return World(f"{world.name}_shifted", world.cells.copy(), world.resolution, origin, starts)


def mirrored(world: World) -> World:
    """Left-right mirror image about the map's vertical centre line."""
    x0 = world.origin[0]
    x1 = x0 + world.cells.shape[1] * world.resolution
    starts = world.starts.copy()
    starts[:, 0] = x0 + x1 - starts[:, 0]
    starts[:, 2] = [wrap_angle(math.pi - t) for t in starts[:, 2]]
    cells = world.cells[:, ::-1].copy()
    return World(f"{world.name}_mirrored", cells, world.resolution, world.origin, starts)


def transposed(world: World) -> World:
    """Mirror image about the line y - oy = x - ox (x and y swap)."""
    (ox, oy), starts = world.origin, world.starts.copy()
    starts[:, 0], starts[:, 1] = ox + (world.starts[:, 1] - oy), oy + (world.starts[:, 0] - ox)
    starts[:, 2] = [wrap_angle(math.pi / 2 - t) for t in world.starts[:, 2]]
    return World(
        f"{world.name}_transposed", world.cells.T.copy(), world.resolution, (ox, oy), starts
    )


def main(out: Path) -> None:
    env1 = resolve_world("env1")
    for world in (shifted(env1, 3.0, 3.0), mirrored(env1), transposed(env1)):
        print(save_world(world, out / f"{world.name}.yaml"))


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/transformed_worlds"))
