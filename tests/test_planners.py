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
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.wiring import make_env


@pytest.mark.parametrize("name", planner_names())
def test_every_planner_maps_a_small_flat_without_a_crash(name):
    env = make_env(EnvConfig(world="flat:100", pose_source="truth", completeness_goal=0.95))
    planner = make_planner(name, env)
    obs, info = env.reset(seed=0, options={"start": 0})
    planner.reset()
    done = False
    while not done and not planner.finished:
        obs, _, terminated, truncated, info = env.step(planner(obs))
        done = terminated or truncated
    assert not info["crashed"] and info["actions"] < 500
    assert env.map_completeness() >= 0.95


def test_an_unknown_planner_is_refused_with_the_names_there_are():
    env = make_env(EnvConfig(world="flat:100", pose_source="truth"))
    with pytest.raises(ConfigError) as err:
        make_planner("astar", env)
    for name in [*planner_names(), "frontier"]:
        assert name in str(err.value)


def test_frontier_is_explore_lite():
    env = make_env(EnvConfig(world="flat:100", pose_source="truth"))
    assert type(make_planner("frontier", env)) is PLANNERS["explore-lite"]
    assert planner_config("frontier") == planner_config("explore-lite")
    assert planner_digest("frontier") == planner_digest("explore-lite")
    assert planner_digest("nearest") != planner_digest("explore-lite")


def test_overrides_and_the_robot_reach_the_config():
    env = make_env(EnvConfig(world="flat:100", pose_source="truth"))
    planner = make_planner("nearest", env, replan_every=3)
    assert planner.cfg.replan_every == 3
    assert planner.cfg.robot_radius == env.cfg.sim.robot.radius
    with pytest.raises(ConfigError, match="unknown keys"):
        make_planner("nearest", env, no_such_field=1)
