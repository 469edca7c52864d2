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


def _random_costs(seed: int, h: int = 40, w: int = 55) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cost = 1.0 + 4.0 * rng.random((h, w)) ** 3  # navigation_cost's range
    cost[rng.random((h, w)) < 0.02] = 20.0  # and the planners' escape price
    cost[rng.random((h, w)) < rng.uniform(0.05, 0.3)] = np.inf
    return cost


@pytest.mark.parametrize("seed", range(6))
def test_cost_to_go_is_the_heap_dijkstra_bit_for_bit(seed):
    from curiosity_mapper.common.planning import cost_to_go, cost_to_go_reference

    cost = _random_costs(seed)
    rng = np.random.default_rng(100 + seed)
    ys, xs = rng.integers(0, cost.shape[0], 5), rng.integers(0, cost.shape[1], 5)
    for gy, gx in zip(ys, xs, strict=True):
        cost[gy, gx] = 1.0
        got = cost_to_go(cost, gy, gx)
        np.testing.assert_array_equal(got, cost_to_go_reference(cost, gy, gx))
        assert got[gy, gx] == 0.0 and np.isinf(got[np.isinf(cost)]).all()


def test_cost_to_go_edge_cases():
    from curiosity_mapper.common.planning import cost_to_go

    cost = np.full((5, 6), np.inf)
    assert np.isinf(cost_to_go(cost, 2, 2)).all()  # nothing finite
    cost[1:4, 1:5] = 3.0
    assert np.isinf(cost_to_go(cost, 0, 0)).all()  # a forbidden start reaches nothing
    got = cost_to_go(cost, 1, 1)
    assert got[1, 4] == 9.0 and got[3, 3] == pytest.approx(6.0 * np.sqrt(2.0))
    cost[2, 2] = 0.0
    with pytest.raises(ValueError, match="positive"):
        cost_to_go(cost, 1, 1)


def test_settle_stops_once_the_targets_are_settled_with_their_final_distances():
    from curiosity_mapper.common.planning import cost_span, cost_to_go, settle

    cost = _random_costs(7, 60, 60)
    cost[5, 5] = cost[50, 52] = cost[30, 8] = 1.0
    full = cost_to_go(cost, 5, 5)
    targets = np.zeros(cost.shape, np.int64)
    targets[30, 8] = 1
    near = np.full(cost.shape, np.inf)
    settle(cost, 5, 5, near, targets, 1, np.empty((3, cost.size), np.int32), *cost_span(cost))
    assert near[30, 8] == full[30, 8] and np.isfinite(near).sum() < np.isfinite(full).sum()
    settled = near <= near[30, 8]  # what was settled before it is final too
    np.testing.assert_array_equal(near[settled], full[settled])
