"""The distance transform the planners stand on, against its plain twin."""

import numpy as np
import pytest

from curiosity_mapper.common.catalog import resolve_world
from curiosity_mapper.common.planning import wall_distance, wall_distance_reference


@pytest.mark.parametrize("seed", range(4))
def test_wall_distance_matches_the_brute_force_twin(seed):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(5, 40, 2)
    solid = (rng.random((h, w)) < rng.uniform(0.0, 0.3)).astype(np.uint8)
    for cap in (1, 3, 50):
        got = wall_distance(solid, 0.05, cap)
        np.testing.assert_allclose(got, wall_distance_reference(solid, 0.05, cap), atol=1e-9)


def test_wall_distance_edge_cases():
    empty = np.zeros((1, 7), np.uint8)  # one row: every cell is next to the border
    np.testing.assert_allclose(wall_distance(empty, 1.0, 10), np.ones((1, 7)))
    full = np.ones((3, 3), np.uint8)
    assert not wall_distance(full, 0.1, 5).any()
    room = np.zeros((9, 9), np.uint8)
    assert wall_distance(room, 1.0, 10)[4, 4] == 5.0  # 5 cells to the outer ring


def test_wall_distance_on_a_flat_agrees_with_the_twin_where_it_is_checked():
    world = resolve_world("env1")
    d = wall_distance(world.solid, world.resolution, 20)
    assert d.shape == world.solid.shape and d.max() == pytest.approx(1.0)
    crop = world.solid[40:80, 40:80]  # the twin is slow: a corner of the flat
    np.testing.assert_allclose(
        wall_distance(crop, world.resolution, 20),
        wall_distance_reference(crop, world.resolution, 20),
    )
