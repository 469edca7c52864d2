"""The optional collision monitor: what it lets through,
what it slows, and that it keeps a reckless policy from crashing in a flat."""

import numpy as np
import pytest

from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig
from curiosity_mapper.actors.safety import CollisionMonitor
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.raycast import beam_offsets
from curiosity_mapper.common.robot import RobotConfig
from curiosity_mapper.evaluate import run_episode

OFFSETS = beam_offsets(80)


def wall_ahead(distance: float) -> np.ndarray:
    """Ranges of a straight wall ``distance`` ahead (x = distance), nothing elsewhere."""
    cos = np.cos(OFFSETS)
    with np.errstate(divide="ignore"):
        r = np.where(cos > 1e-6, distance / cos, np.inf)
    return np.minimum(r, 10.0)


def monitor(keep=0.3):
    return CollisionMonitor(OFFSETS, RobotConfig(), max_range=10.0, keep=keep)


def test_clear_space_passes_the_action_unchanged():
    m = monitor()
    out = m(np.full(80, 10.0), np.array([1.0, -0.4]))
    assert out.tolist() == pytest.approx([1.0, -0.4]) and m.interventions == 0
    out = m(wall_ahead(0.8), np.array([1.0, 0.0]))  # 0.2 m of travel leaves 0.6 m
    assert out[0] == 1.0 and m.interventions == 0


def test_a_wall_ahead_cuts_the_speed_to_what_keeps_the_margin():
    m = monitor(keep=0.3)
    # 0.42 m to the wall: 0.2 m (full) or 0.15 m would leave < 0.3 m, 0.1 m leaves 0.32
    out = m(wall_ahead(0.42), np.array([0.9, 0.0]))
    assert out[0] == pytest.approx(0.45) and out[1] == 0.0
    assert m.interventions == 1
    # at the margin already: no forward motion, the turn goes through
    out = m(wall_ahead(0.3), np.array([1.0, 0.7]))
    assert out[0] == 0.0 and out[1] == pytest.approx(0.7)
    assert m.interventions == 2


def test_moving_away_from_a_close_wall_is_allowed():
    # a wall 0.25 m behind (inside the margin) and open space ahead
    cos = np.cos(OFFSETS)
    with np.errstate(divide="ignore"):
        behind = np.where(cos < -1e-6, -0.25 / cos, np.inf)
    out = monitor()(np.minimum(behind, 10.0), np.array([1.0, 0.0]))
    assert out[0] == 1.0


def test_steering_curves_away_from_an_obstacle_the_commanded_arc_would_meet():
    ranges = np.full(80, 10.0)
    ranges[10] = 0.33  # a table leg 0.33 m away, 45 deg to the left
    ahead = np.array([1.0, 0.0])
    assert monitor()(ranges, ahead)[0] == 0.0  # no speed keeps 0.3 m going straight
    steering = CollisionMonitor(OFFSETS, RobotConfig(), max_range=10.0, keep=0.3, steer=True)
    out = steering(ranges, ahead)
    # the gentlest right turn that passes, at the fastest speed that keeps 0.3 m
    assert out.tolist() == pytest.approx([0.25, -0.5]) and steering.interventions == 1
    centres = steering.arc(0.25 * 0.4, -0.5 * RobotConfig().w_max)
    assert steering.clearance(steering.points(ranges), centres) >= 0.3
    assert steering(np.full(80, 10.0), ahead).tolist() == [1.0, 0.0]  # clear: untouched
    boxed = np.full(80, 10.0)
    boxed[1] = 0.22  # a leg just left of ahead, inside the margin: every arc gets closer
    assert steering(boxed, ahead).tolist() == [0.0, -1.0]  # turn in place, away from it


def test_bad_settings_are_refused():
    with pytest.raises(ConfigError):
        CollisionMonitor(OFFSETS, RobotConfig(), 10.0, keep=0.0)


class Reckless:
    """Full speed ahead with a slow random swerve: it finds the walls."""

    finished = False

    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)

    def reset(self):
        pass

    def __call__(self, obs):
        return np.array([1.0, self.rng.uniform(-0.3, 0.3)], np.float32)


def test_the_monitor_keeps_a_reckless_policy_from_crashing():
    env = ApartmentExploreEnv(EnvConfig(world="env1", start="fixed", max_actions=150))
    plain = [run_episode(env, Reckless(s), 0, s) for s in range(3)]
    assert all(r["crashed"] for r in plain)  # without it, it crashes every time
    guard = CollisionMonitor(env.sim.offsets, env.cfg.sim.robot, env.cfg.sim.lidar.max_range)
    guarded = [run_episode(env, Reckless(s), 0, s, monitor=guard) for s in range(3)]
    assert not any(r["crashed"] for r in guarded)
    assert all(r["safety_interventions"] > 0 for r in guarded)
    assert all(r["actions"] == 150 for r in guarded)


def test_evaluate_reports_the_monitor_as_its_own_row(tmp_path):
    from curiosity_mapper.evaluate import evaluate

    cfg = EnvConfig(max_actions=40, completeness_goal=0.99)
    doc = evaluate("random", ["env1"], 1, 1, tmp_path, cfg, poses="truth", safety=0.3)
    assert (tmp_path / "random+safety.json").is_file()
    assert doc["safety_keep_m"] == 0.3 and "safety_interventions" in doc
    assert "safety_interventions" in doc["runs"][0]
    with pytest.raises(ConfigError, match="safety"):
        evaluate("random", ["env1"], 1, 1, None, cfg, poses="truth", safety=-1.0)


def test_evaluate_reports_the_explored_stop_as_its_own_row(tmp_path):
    """``--explored-stop`` is a protocol option, not the policy: its rows are
    ``+stop`` and every run says whether the rule ended it."""
    from curiosity_mapper.evaluate import evaluate

    cfg = EnvConfig(max_actions=40, completeness_goal=0.99, explored_stop=10)
    doc = evaluate("random", ["env1"], 1, 1, tmp_path, cfg, poses="truth")
    assert (tmp_path / "random+stop.json").is_file()
    assert doc["explored_stop"] == 10 and doc["explored"] == sum(r["explored"] for r in doc["runs"])
    plain = evaluate("random", ["env1"], 1, 1, None, EnvConfig(max_actions=40), poses="truth")
    assert "explored" not in plain["runs"][0] and "explored_stop" not in plain
