"""experiments/stop_gap.py: where a map's known cells lie against the footprint."""

from __future__ import annotations

import numpy as np
import pytest

from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.common.world import FREE, OCCUPIED, UNKNOWN, World
from tests.script_module import load_script


def room_world() -> World:
    """A 10 x 10-cell room (8 x 8 free inside a 1-cell wall), a 2-cell-thick
    wall on its right, a free cell beyond that, the rest unknown."""
    cells = np.full((12, 16), UNKNOWN, np.int8)
    cells[1:11, 1:11] = OCCUPIED
    cells[2:10, 2:10] = FREE
    cells[1:11, 11] = OCCUPIED  # the wall's second cell: not touching the floor
    cells[5, 12] = FREE  # floor beyond the wall, not reachable
    return World("room", cells, 0.1, (0.0, 0.0), np.array([[0.5, 0.5, 0.0]]))


def test_the_shares_split_known_cells_by_where_they_lie():
    mod = load_script("stop_gap")
    world = room_world()
    fp = world.footprint(0)
    assert fp.sum() == 100  # 64 floor cells and the 36 wall cells that touch them
    grid = OccupancyGrid((14, 18), 0.1, (-0.1, -0.1))  # one cell of margin all round
    known = np.zeros((12, 16), bool)
    known[2:10, 2:9] = True  # 56 floor cells; one column of floor unseen
    known[3, 11] = True  # inside the thick wall
    known[5, 12] = True  # the floor beyond it
    known[0, 0:4] = True  # the unknown outside
    grid.visits[1:13, 1:17][known] = 1
    grid.visits[0, 0] = 1  # in the margin: beyond the world's extent
    out = mod.shares(world, grid, 0)
    assert out["true"] == pytest.approx(56 / 100)
    assert out["outside_occupied"] == pytest.approx(1 / 100)
    assert out["outside_free"] == pytest.approx(1 / 100)
    assert out["outside_unknown"] == pytest.approx(5 / 100)
    assert out["estimate"] == pytest.approx(63 / 100)  # every known cell, as the RBPF counts
    parts = ("true", "outside_occupied", "outside_free", "outside_unknown")
    assert sum(out[k] for k in parts) == pytest.approx(out["estimate"])
