"""The explorer's planning map is the planners' one, computed on the known
box only (cell for cell), and its follower's scan guard."""

from __future__ import annotations

import numpy as np
import pytest

from curiosity_mapper.actors.env import EnvConfig
from curiosity_mapper.actors.explorer import (
    Chooser,
    ChooserConfig,
    LinearScorer,
    info_gain_weights,
    make_chooser,
)
from curiosity_mapper.actors.explorer.planning import (
    classify_cells,
    classify_cells_reference,
    cropped_planning_map,
)
from curiosity_mapper.actors.planners import make_planner
from curiosity_mapper.actors.planners.base import FrontierPlanner
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.wiring import make_env


def _states(world: str, every: int, count: int):
    """(grid copy, pose) every ``every`` actions of info-gain on ``world``."""
    env = make_env(EnvConfig(world=world, pose_source="truth"))
    policy = make_planner("info-gain", env)
    obs, _ = env.reset(seed=0, options={"start": 0})
    policy.reset()
    out = [(None, None)]  # the empty grid first
    grid = env.pose_source.map()
    empty = type(grid)(grid.visits.shape, grid.resolution, grid.origin)
    out[0] = (empty, np.array(obs[80:83], dtype=np.float64))
    for step in range(every * count):
        obs, *_ = env.step(policy(obs))
        if step % every == every - 1:
            g = env.pose_source.map()
            copy = type(g)(g.visits.shape, g.resolution, g.origin)
            copy.counts[:] = g.counts
            out.append((copy, np.array(obs[80:83], dtype=np.float64)))
    env.close()
    return out, policy


@pytest.mark.parametrize("world", ["aws-small-house", "flat:1001"])
def test_the_cropped_map_equals_the_full_grids_cell_for_cell(world):
    states, planner = _states(world, every=15, count=4)
    for grid, pose in states:
        full = FrontierPlanner.planning_map(planner, grid, pose)
        crop = cropped_planning_map(planner, grid, pose)
        assert crop.robot == full.robot
        for name in ("known", "free", "walls", "cost", "dist"):
            np.testing.assert_array_equal(getattr(crop, name), getattr(full, name), err_msg=name)
    assert np.isfinite(crop.dist).sum() > 1000  # the last state has a real map to plan on


def test_classify_cells_matches_its_plain_twin():
    rng = np.random.default_rng(3)
    counts = np.zeros((40, 50, 2), np.int32)
    counts[5:30, 8:41, 1] = rng.integers(0, 6, (25, 33))
    counts[..., 0] = np.minimum(rng.integers(0, 6, (40, 50)), counts[..., 1])
    for got, want in zip(
        classify_cells(counts, 0.25, 0.6), classify_cells_reference(counts, 0.25, 0.6), strict=True
    ):
        np.testing.assert_array_equal(got, want)
    box = classify_cells(np.zeros((4, 4, 2), np.int32), 0.25, 0.6)[3]
    assert box.tolist() == [0, 0, 0, 0]


def test_the_followers_collision_monitor_slows_the_robot_only_near_a_wall_ahead(monkeypatch):
    env = make_env(EnvConfig(world="flat:1001", pose_source="truth"))
    chooser = make_chooser(env, LinearScorer(info_gain_weights(0.1)))
    assert chooser.monitor is not None and chooser.monitor.keep == 0.3
    # the planner's part asks for full speed ahead; what reaches the robot is the monitor's
    monkeypatch.setattr(FrontierPlanner, "__call__", lambda self, obs: np.array([1.0, 0.0]))
    obs = np.zeros(env.observation_space.shape, np.float32)
    obs[:80] = 5.0
    assert chooser(obs).tolist() == [1.0, 0.0] and chooser.monitor.interventions == 0
    obs[0] = 0.4  # a wall 0.4 m straight ahead: a full-speed action would end 0.2 m from it
    slowed = chooser(obs)
    assert 0.0 <= slowed[0] < 1.0 and chooser.monitor.interventions == 1
    obs[0], obs[40] = 5.0, 0.25  # straight behind: no reason to slow down
    assert chooser(obs)[0] == 1.0 and chooser.monitor.interventions == 1
    assert make_chooser(env, LinearScorer(info_gain_weights(0.1)), safety_keep=0.0).monitor is None
    env.close()


def test_pair_cells_is_cost_to_go_between_the_cells_stopped_early():
    from curiosity_mapper.actors.explorer.planning import pair_cells, pair_cells_reference

    rng = np.random.default_rng(3)
    cost = rng.uniform(1.0, 3.0, (60, 80))
    cost[rng.random(cost.shape) < 0.2] = np.inf
    cost[30, 10:70] = np.inf  # a wall with a gap
    cost[30, 40] = 1.0
    cells = [(5, 5), (50, 70), (29, 40), (31, 40), (10, 60), (55, 3)]
    cells = [(y, x) for y, x in cells]
    for y, x in cells:
        cost[y, x] = 1.0
    ys, xs = np.array([c[0] for c in cells]), np.array([c[1] for c in cells])
    got = pair_cells(cost, ys, xs)
    np.testing.assert_array_equal(got, pair_cells_reference(cost, ys, xs))
    assert np.isfinite(got).any() and (np.diag(got) == 0).all()
    cost[5, 5] = np.inf  # a forbidden cell reaches nothing, and nothing reaches it
    got = pair_cells(cost, ys, xs)
    np.testing.assert_array_equal(got, pair_cells_reference(cost, ys, xs))
    assert np.isinf(got[0]).all() and np.isinf(got[1:, 0]).all()


def test_shortest_open_tour_is_the_shortest_of_every_order():
    from curiosity_mapper.actors.explorer.planning import (
        shortest_open_tour,
        shortest_open_tour_reference,
    )

    rng = np.random.default_rng(4)
    for n in range(1, 8):
        pts = rng.uniform(0, 10, (n, 2))
        metres = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1)) * rng.uniform(
            1.0, 1.5, (n, n)
        )  # not symmetric, as Dijkstra over entering costs is not
        got = list(shortest_open_tour(metres))
        assert got == shortest_open_tour_reference(metres)
        assert sorted(got) == list(range(1, n))


def _room_behind_a_wall(gap_cols: slice) -> OccupancyGrid:
    # 3 x 3 m at 5 cm, seen free; a wall across row 30 with one gap; the top
    # ten rows unknown: one frontier along row 49, behind the wall
    grid = OccupancyGrid((60, 60), 0.05, (0.0, 0.0))
    grid.counts[:, :, 1] = 3
    grid.counts[29:31, :, 0] = 3
    grid.counts[29:31, gap_cols, 0] = 0
    grid.counts[50:, :, :] = 0
    return grid


@pytest.mark.parametrize("detour", [0.0, 0.5])
def test_a_goal_whose_way_the_map_shuts_gets_its_patience_again(detour):
    # the robot stands still below the wall; its goal's path runs through the
    # right-hand gap, then the map shuts it and opens one on the far left: the
    # path is ~2 m longer. With the detour rule that is not a lack of progress
    # and the goal's patience starts again; without it, it runs on
    grids = {"now": _room_behind_a_wall(slice(38, 56))}
    cfg = ChooserConfig(replan_every=5, patience=25, detour=detour, safety_keep=0.0)
    chooser = Chooser(lambda: grids["now"], cfg, 80, LinearScorer(info_gain_weights(0.2)))
    obs = np.concatenate([np.full(80, 10.0), [2.3, 0.5, 0.0]]).astype(np.float32)
    for _ in range(3):
        chooser(obs)
    goal, short = chooser.goal_xy, chooser.best_distance
    grids["now"] = _room_behind_a_wall(slice(2, 20))
    for _ in range(3):  # the 6th action replans on the shut map
        chooser(obs)
    assert chooser.goal_xy == pytest.approx(goal, abs=0.5)  # the same goal, kept
    if detour:
        assert chooser.since_progress == 0 and chooser.best_distance > short + 1.0
    else:
        assert chooser.since_progress == 4 and chooser.best_distance == short
    actions = 0
    while not chooser.blacklist and actions < 60:  # standing still: given up in the end
        chooser(obs)
        actions += 1
    assert actions == (26 if detour else 22)
