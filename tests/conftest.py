import numpy as np
import pytest

from curiosity_mapper.common.world import FREE, OCCUPIED, World


def box_world(width_cells: int = 40, height_cells: int = 30, res: float = 0.05, wall: int = 2):
    """A rectangular room: free interior, ``wall`` cells of wall around it."""
    cells = np.full((height_cells, width_cells), OCCUPIED, dtype=np.int8)
    cells[wall:-wall, wall:-wall] = FREE
    cx = width_cells * res / 2
    cy = height_cells * res / 2
    return World("box", cells, res, (0.0, 0.0), np.array([[cx, cy, 0.0]]))


@pytest.fixture
def box():
    return box_world()
