import numpy as np
import pytest
import torch

from curiosity_mapper.common.world import FREE, OCCUPIED, World

# The in-process learning tests make thousands of small DDPG updates. With
# torch's default of one thread per core, OpenMP's workers spin against every
# other process on a shared machine: on this 2-core host, with a training run
# beside it, one update took 66 ms on 2 threads and 8.6 ms on 1. The learner
# and the actors run on one thread for the same reason (--torch-threads).
torch.set_num_threads(1)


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
