"""experiments/route_returns.py: what each reward pays for a route."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from curiosity_mapper.common.errors import ConfigError
from tests.script_module import ROOT, load_script

POLICY = ROOT / "results" / "policies" / "curiosity_general.pt"


def test_discounted_is_the_value_from_the_start():
    mod = _script()
    assert mod.discounted([1.0, 1.0, 1.0], 0.5) == pytest.approx(1.75)
    assert mod.discounted([0.0, 0.0, 50.0], 0.99) == pytest.approx(50 * 0.99**2)
    assert mod.discounted([], 0.99) == 0.0


def test_the_tap_leaves_the_env_reward_and_records_all_four():
    mod = _script()
    env = mod.ApartmentExploreEnv(
        mod.EnvConfig(pose_source="truth", max_actions=40), world="flat:100"
    )
    tap = env.reward_fn = mod.RewardTap(env.reward_fn, env.cfg.rewards)
    env.reset(seed=0, options={"start": 0})
    start = env.map_completeness()
    rng = np.random.default_rng(3)
    paid, done, info = [], False, {}
    while not done:
        _, r, terminated, truncated, info = env.step(rng.uniform([0.3, -0.5], [1.0, 0.5]))
        paid.append(r)
        done = terminated or truncated
    assert set(tap.paid) == {"curiosity", "sparse", "oracle", "infogain"}
    assert all(len(v) == len(paid) for v in tap.paid.values())
    # The env's reward is curiosity: its own fresh twin pays the same.
    assert tap.paid["curiosity"] == pytest.approx(paid)
    assert any(p > 0 for p in paid[1:])  # a novel position was paid on the way
    if not info["crashed"]:
        # Oracle telescopes to 100 x the completeness gained; sparse paid nothing.
        gain = 100 * (env.map_completeness() - start)
        assert sum(tap.paid["oracle"]) == pytest.approx(gain, abs=1e-6)
        assert sum(tap.paid["sparse"]) == 0.0
    env.close()


def test_drive_reports_a_route_under_every_reward():
    mod = _script()
    cfg, _ = mod.eval_config_for(str(POLICY))
    out = mod.drive(replace(cfg, max_actions=25), str(POLICY), "flat:100", 0.99)
    assert out["actions"] == 25 or out["crashed"]
    assert out["length_m"] > 0 and 0 < out["completeness"] <= 1
    for k in ("curiosity", "sparse", "oracle", "infogain"):
        # All non-negative before a terminal case, so discounting can only shrink them.
        assert out["return"][k] <= out["sum"][k] + 1e-9 or out["crashed"]
    assert out["sum"]["oracle"] > 0 and out["novel_positions"] >= 1


def test_summary_counts_routes_above_frontiers():
    mod = _script()

    def run(length, cur, ora):
        ret = {"curiosity": cur, "sparse": 0.0, "oracle": ora, "infogain": 0.0}
        return {"length_m": length, "completeness": 0.99, "crashed": False,
                "novel_positions": 3, "return": ret, "sum": ret}  # fmt: skip

    rows = [
        {"frontier": run(10, 5.0, 50.0), "p": run(15, 6.0, 40.0)},
        {"frontier": run(20, 5.0, 50.0), "p": run(20, 4.0, 55.0)},
    ]
    s = mod.summary(rows, ["frontier", "p"])
    assert s["p"]["length_m_mean"] == 17.5 and s["frontier"]["return_mean"]["curiosity"] == 5.0
    assert s["p"]["return_above_frontier"] == {
        "curiosity": 1,
        "sparse": 0,
        "oracle": 1,
        "infogain": 0,
    }
    assert "return_above_frontier" not in s["frontier"]


def test_refuses_test_worlds_and_two_files_of_one_name(tmp_path):
    mod = _script()
    with pytest.raises(ConfigError, match="test world"):
        mod.route_returns([str(POLICY)], "env3")
    twin = tmp_path / POLICY.name
    twin.write_bytes(POLICY.read_bytes())
    with pytest.raises(ConfigError, match="two explorers"):
        mod.route_returns([str(POLICY), str(twin)], "flat:100")


def _script():
    return load_script("route_returns")


def test_length_sensitivity_is_the_slope_of_return_over_route_length():
    mod = _script()

    def run(length, ret):
        r = {k: ret for k in ("curiosity", "sparse", "oracle", "infogain")}
        return {"length_m": length, "completeness": 0.99, "crashed": False,
                "novel_positions": 3, "return": r, "sum": r}  # fmt: skip

    # Every metre over frontier's 10 m costs 0.5 of return: slope -5 per 1 x.
    rows = [{"world": f"flat:{i}", "frontier": run(10, 20.0), "p": run(10 + i, 20.0 - 0.5 * i)}
            for i in range(1, 6)]  # fmt: skip
    doc = mod.finish({"rows": rows})
    assert doc["length_sensitivity"]["oracle"]["slope_per_x"] == pytest.approx(-5.0)
    assert doc["length_sensitivity"]["oracle"]["correlation"] == pytest.approx(-1.0)
    assert doc["length_sensitivity"]["oracle"]["slope_share"] == pytest.approx(-0.25)
    assert doc["summary"]["p"]["return_above_frontier"]["curiosity"] == 0
    flat = [{"world": "a", "frontier": run(10, 5.0), "p": run(12, 5.0)}] * 3
    assert mod.finish({"rows": flat})["length_sensitivity"]["curiosity"]["slope_per_x"] is None
