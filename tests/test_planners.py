"""The classical planners: the registry, each rule on hand-made grids, the
kernels against their twins, and every planner mapping a small flat."""

import numpy as np
import pytest

from curiosity_mapper.actors.env import EnvConfig
from curiosity_mapper.actors.planners import (
    PLANNERS,
    make_planner,
    planner_config,
    planner_digest,
    planner_names,
)
from curiosity_mapper.actors.planners.distance_advantage import DistanceAdvantage
from curiosity_mapper.actors.planners.kernels import (
    mean_distance,
    mean_distance_reference,
    visible_unknown,
    visible_unknown_reference,
)
from curiosity_mapper.actors.planners.nearest import Nearest
from curiosity_mapper.actors.planners.tsp import open_tour
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.wiring import make_env


@pytest.fixture(scope="module")
def flat():
    env = make_env(EnvConfig(world="flat:100", pose_source="truth", completeness_goal=0.95))
    yield env
    env.close()


@pytest.mark.parametrize("name", planner_names())
def test_every_planner_maps_a_small_flat_without_a_crash(name, flat):
    env = flat
    planner = make_planner(name, env)
    obs, info = env.reset(seed=0, options={"start": 0})
    planner.reset()
    done = False
    while not done and not planner.finished:
        obs, _, terminated, truncated, info = env.step(planner(obs))
        done = terminated or truncated
    assert not info["crashed"] and info["actions"] < 500
    assert env.map_completeness() >= 0.95


def test_an_unknown_planner_is_refused_with_the_names_there_are(flat):
    env = flat
    with pytest.raises(ConfigError) as err:
        make_planner("astar", env)
    for name in [*planner_names(), "frontier"]:
        assert name in str(err.value)


def test_frontier_is_explore_lite(flat):
    env = flat
    assert type(make_planner("frontier", env)) is PLANNERS["explore-lite"]
    assert planner_config("frontier") == planner_config("explore-lite")
    assert planner_digest("frontier") == planner_digest("explore-lite")
    assert planner_digest("nearest") != planner_digest("explore-lite")


def test_overrides_and_the_robot_reach_the_config(flat):
    env = flat
    planner = make_planner("nearest", env, replan_every=3)
    assert planner.cfg.replan_every == 3
    assert planner.cfg.robot_radius == env.cfg.sim.robot.radius
    with pytest.raises(ConfigError, match="unknown keys"):
        make_planner("nearest", env, no_such_field=1)


# -- the kernels and their twins ------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_the_gain_kernel_matches_its_twin(seed):
    rng = np.random.default_rng(seed)
    known = rng.random((40, 55)) < 0.6
    walls = known & (rng.random((40, 55)) < 0.08)
    for y, x, rays, reach in ((20, 27, 60, 30.0), (3, 50, 17, 12.5), (0, 0, 90, 200.0)):
        assert visible_unknown(known, walls, y, x, rays, reach) == visible_unknown_reference(
            known, walls, y, x, rays, reach
        )


@pytest.mark.parametrize("seed", range(4))
def test_the_mean_distance_kernel_matches_its_twin(seed):
    rng = np.random.default_rng(seed)
    cost = np.where(rng.random((30, 40)) < 0.25, np.inf, 1.0 + 4.0 * rng.random((30, 40)))
    cost[15, 20] = 1.0
    targets = rng.random((30, 40)) < 0.1
    mean, reached = mean_distance(cost, 15, 20, targets)
    ref_mean, ref_reached = mean_distance_reference(cost, 15, 20, targets)
    assert reached == ref_reached > 0 and mean == ref_mean  # the same sums, in the same order
    assert mean_distance(cost, 15, 20, np.zeros_like(targets)) == (0.0, 0)


# -- the rules on hand-made maps ---------------------------------------------------


def junction_grid() -> OccupancyGrid:
    """A 4.5 m x 5 m room (its walls seen) with an unseen patch 1.6 m right of
    the robot, and a 1.25 m wide corridor going 2.35 m left from the room's
    door to a dead end not seen yet; the robot stands in the door."""
    grid = OccupancyGrid((120, 160), 0.05, (0.0, 0.0))
    free = np.zeros((120, 160), bool)
    free[10:110, 60:150] = True  # the room
    free[48:73, 15:60] = True  # the corridor
    walls = np.zeros_like(free)
    walls[[9, 110], 59:151] = True
    walls[9:111, [59, 150]] = True
    walls[[47, 73], 15:60] = True
    walls[48:73, 59] = False  # the door
    free[50:71, 95:101] = False  # the unseen patch in the room
    grid.visits[free | walls] = 5
    grid.hits[walls] = 5
    return grid


def test_distance_advantage_finishes_the_dead_end_that_nearest_leaves():
    grid = junction_grid()
    pose = np.array([62 * 0.05, 60 * 0.05, 0.0])
    nearest, _ = Nearest(lambda: grid).frontiers(grid, pose)
    advantage, _ = DistanceAdvantage(lambda: grid).frontiers(grid, pose)
    assert len(nearest) == 2
    in_room = [f for f in nearest if f.centroid[0] > 3.0]
    assert nearest[0] is in_room[0]  # the patch is nearer (1.6 m against 2.35 m)
    assert advantage[0].centroid[0] < 1.0  # the corridor's end: far from the room's space
    assert advantage[0].distance > advantage[1].distance


def line_costs(xs: list[float]) -> np.ndarray:
    xs = np.asarray(xs)
    return np.abs(xs[:, None] - xs[None, :])


def test_the_tour_on_a_line_sweeps_it_and_takes_the_short_side_first():
    assert open_tour(line_costs([0.0, 3.0, 1.0, 7.0, 5.0])) == [2, 1, 4, 3]  # from its end
    # The robot at 5 m, frontiers at 0, 4 and 7.5 m: 5-7.5-4-0 is 10 m, the
    # shortest; 5-4-0-7.5 (the nearest first) is 12.5 m.
    assert open_tour(line_costs([5.0, 0.0, 4.0, 7.5])) == [3, 2, 1]
    assert open_tour(np.zeros((2, 2))) == [1] and open_tour(np.zeros((1, 1))) == []


def test_evaluate_takes_every_planner_by_name(flat):
    from curiosity_mapper.actors.planners import FrontierPlanner
    from curiosity_mapper.evaluate import BUILTIN_POLICIES, make_policy, policy_label

    for name in [*planner_names(), "frontier"]:
        assert name in BUILTIN_POLICIES and policy_label(name) == name
        assert isinstance(make_policy(name, flat, 0), FrontierPlanner)
    with pytest.raises(ConfigError, match="distance-advantage"):
        make_policy("nope.pt", flat, 0)


@pytest.mark.parametrize("world", ["flat:1002", "flat:1005"])
def test_the_candidates_kernel_matches_its_twin(world):
    """:func:`find_candidates` (one kernel) against its plain twin (a grid scan
    per cluster) on the maps of an info-gain run, a blacklisted goal included."""
    from curiosity_mapper.actors.env import EnvConfig
    from curiosity_mapper.actors.planners.base import find_candidates, find_candidates_reference
    from curiosity_mapper.wiring import make_env

    env = make_env(EnvConfig(world=world, pose_source="truth"))
    planner = make_planner("info-gain", env)
    obs, _ = env.reset(seed=0, options={"start": 0})
    planner.reset()
    compared = 0
    for step in range(120):
        obs, *_ = env.step(planner(obs))
        if step % 15 == 0:
            if planner.last_frontiers:  # a blacklisted goal must drop out of both lists
                planner.blacklist = [planner.last_frontiers[-1].centroid]
            view = planner.planning_map(env.pose_source.map(), obs[80:83].astype(np.float64))
            fast, fast_unreachable = find_candidates(view, 0.5, planner.blacklist)
            slow, slow_unreachable = find_candidates_reference(view, 0.5, planner.blacklist)
            assert [(f.size, f.goal, f.distance) for f in fast] == [
                (f.size, f.goal, f.distance) for f in slow
            ]
            for a, b in zip(fast, slow, strict=True):
                assert a.centroid == pytest.approx(b.centroid, abs=1e-9)
            assert fast_unreachable == slow_unreachable
            compared += len(fast)
            planner.blacklist = []
    env.close()
    assert compared >= 10
