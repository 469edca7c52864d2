"""Hand-drawn occupancy grids for the map-feature tests."""

from __future__ import annotations

import numpy as np

from curiosity_mapper.common.occupancy import OccupancyGrid

RES = 0.05  # metres per cell, as the env's maps


def grid_from(cells: np.ndarray) -> OccupancyGrid:
    """A map from a picture: '.' free, '#' wall, ' ' unknown (row 0 = y 0)."""
    grid = OccupancyGrid(cells.shape, RES, (0.0, 0.0))
    grid.visits[cells != " "] = 4
    grid.hits[cells == "#"] = 4
    return grid
