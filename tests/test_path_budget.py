"""experiments/path_budget.py: a policy's path split against frontier's."""

from __future__ import annotations

from dataclasses import replace

import pytest

from curiosity_mapper.common.errors import ConfigError
from tests.script_module import ROOT, load_script

POLICY = ROOT / "results" / "policies" / "curiosity_general.pt"


def _steps(metres: list[float], completeness: list[float], reachable: list[bool]) -> list:
    return list(zip(metres, completeness, reachable, strict=True))


def test_split_finds_frontiers_completeness_and_the_stop_point():
    mod = _script()
    frontier = {"steps": _steps([1.0, 2.0, 3.0], [0.5, 0.8, 0.9], [True] * 3), "completeness": 0.9}
    # The policy passes 90 % at 4 m, then drives 4 actions with nothing reachable.
    policy = {
        "steps": _steps(
            [1, 2, 3, 4, 5, 6, 7, 8],
            [0.3, 0.6, 0.85, 0.91, 0.92, 0.92, 0.93, 0.93],
            [True, True, True, True, False, False, False, False],
        ),
        "completeness": 0.93,
        "crashed": False,
    }
    row = mod.split(policy, frontier, stop=3, max_actions=8)
    assert row["frontier_m"] == 3.0 and row["frontier_completeness"] == 0.9
    assert row["final_m"] == 8 and row["actions"] == 8 and row["at_limit"]
    assert row["at_frontier_m"] == 4  # the first step at >= 90 %
    assert row["stop_m"] == 7 and row["stop_completeness"] == 0.93 and row["stopped"]
    # A stop longer than the unreachable stretch never fires: the end stands.
    late = mod.split(policy, frontier, stop=5, max_actions=500)
    assert late["stop_m"] == 8 and not late["stopped"] and not late["at_limit"]
    # A reachable frontier resets the count.
    policy["steps"][5] = (6, 0.92, True)
    assert not mod.split(policy, frontier, stop=3, max_actions=8)["stopped"]


def test_summary_ratios_are_sums_over_flats():
    mod = _script()
    rows = [
        {"frontier_m": 10.0, "final_m": 15.0, "stop_m": 12.0, "at_frontier_m": 11.0,
         "crashed": False, "at_limit": True, "final_completeness": 0.98,
         "frontier_completeness": 0.97},
        {"frontier_m": 30.0, "final_m": 30.0, "stop_m": 30.0, "at_frontier_m": None,
         "crashed": True, "at_limit": False, "final_completeness": 0.5,
         "frontier_completeness": 0.99},
    ]  # fmt: skip
    s = mod.summary(rows)
    assert s["final_x_frontier"] == pytest.approx(45 / 40, abs=1e-3)
    assert s["stop_x_frontier"] == pytest.approx(42 / 40, abs=1e-3)
    assert s["reached_frontier_completeness"] == 1
    assert s["at_frontier_x_frontier"] == pytest.approx(1.1)
    assert s["final_x_frontier_where_reached"] == pytest.approx(1.5)
    assert (s["crashes"], s["at_limit"]) == (1, 1)
    assert s["ended_x_frontier"] is None  # one stalled, one crashed: none ended
    assert s["limit_share_of_excess"] == pytest.approx(1.0)  # all 5 m over are the stall's
    rows.append(
        {"frontier_m": 20.0, "final_m": 25.0, "stop_m": 25.0, "at_frontier_m": 24.0,
         "crashed": False, "at_limit": False, "final_completeness": 0.99,
         "frontier_completeness": 0.99}
    )  # fmt: skip
    s = mod.summary(rows)
    assert s["ended_x_frontier"] == pytest.approx(1.25)
    assert s["limit_share_of_excess"] == pytest.approx(0.5)  # 5 of the 10 m over
    assert s["at_limit_left"] is None  # rows from before the probe: nothing to count
    for row, left in zip(rows, ("field", "both", "both"), strict=True):
        row["left"] = left
    assert mod.summary(rows)["at_limit_left"] == {"both": 0, "field": 1, "explorer": 0, "none": 0}


def test_trace_is_the_episode_the_env_ran():
    mod = _script()
    cfg, _ = mod.eval_config_for(str(POLICY))
    out = mod.trace(replace(cfg, max_actions=20), str(POLICY), "flat:100")
    steps = out["steps"]
    assert len(steps) == 20
    metres = [s[0] for s in steps]
    assert metres == sorted(metres) and metres[-1] > 0
    assert all(0 <= s[1] <= 1 for s in steps) and out["completeness"] >= steps[-1][1] - 1e-9
    assert steps[0][2]  # at the start there is a frontier to reach
    assert out["left"] == "both"  # 20 actions in, both see the rest of the flat


def test_what_is_left_reads_the_field_and_the_explorer_on_one_map():
    mod = _script()
    env = mod.ApartmentExploreEnv(
        mod.EnvConfig(pose_source="truth", frontier_field=8, explored_stop=mod.NEVER),
        world="flat:100",
    )
    env.reset(seed=0, options={"start": 0})
    assert mod.what_is_left(env) == "both"
    # Everything mapped as free: no frontier is left for either of them.
    env.pose_source.map().hits[:] = 0
    env.pose_source.map().visits[:] = 1
    env.frontiers.cost = float("inf")
    assert mod.what_is_left(env) == "none"
    # The field alone still reports one (the gap case).
    env.frontiers.cost = 2.0
    assert mod.what_is_left(env) == "field"
    env.close()
    blind = mod.ApartmentExploreEnv(mod.EnvConfig(pose_source="truth", frontier_field=8))
    blind.reset(seed=0)
    with pytest.raises(ConfigError, match="frontier cost"):
        mod.what_is_left(blind)  # without the stop the env keeps no cost to read
    blind.close()


def test_budget_refuses_a_test_world_and_a_bad_stop():
    mod = _script()
    with pytest.raises(ConfigError, match="test world"):
        mod.budget(str(POLICY), "env2")
    with pytest.raises(ConfigError, match="stop"):
        mod.budget(str(POLICY), "flat:100", stop=0)


def _script():
    return load_script("path_budget")
