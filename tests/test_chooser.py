"""The learned explorer's frontier chooser: its features by hand, and its
starting point, which must be exactly information gain per metre."""

from __future__ import annotations

import math

import numpy as np
import pytest

from curiosity_mapper.actors.explorer.chooser import (
    FEATURES,
    GAIN_FLOOR,
    ISOLATION_CAP,
    LinearScorer,
    candidate_features,
    info_gain_weights,
)


def test_features_of_two_candidates_by_hand():
    # robot at the origin facing +x; goal A 3 m ahead (path 4 m), goal B 4 m to the left (path 4 m)
    pose = np.array([0.0, 0.0, 0.0])
    goals = np.array([[3.0, 0.0], [0.0, 4.0]])
    phi = candidate_features(
        np.array([2.0, 6.0]), np.array([4.0, 4.0]), np.array([1.0, 3.0]), goals, pose, (0.0, 4.2)
    )
    f = {name: phi[:, k] for k, name in enumerate(FEATURES)}
    assert f["log_gain"] == pytest.approx(np.log(np.array([2.0, 6.0]) + GAIN_FLOOR))
    assert f["path_m"].tolist() == [4.0, 4.0] and f["extra_path_m"].tolist() == [0.0, 0.0]
    assert f["log_size"] == pytest.approx(np.log1p([1.0, 3.0]))
    assert f["straightness"] == pytest.approx([0.75, 1.0])
    assert f["heading_cos"] == pytest.approx([1.0, 0.0], abs=1e-12)
    assert f["current_goal"].tolist() == [0.0, 1.0]  # B is within 0.5 m of the current goal
    assert f["isolation_m"] == pytest.approx([5.0, 5.0])  # the 3-4-5 triangle
    assert f["advantage_m"] == pytest.approx([1.0, 1.0])  # 5 m to the other - 4 m of path
    assert f["gain_share"] == pytest.approx([0.25, 0.75])


def test_a_lone_candidate_is_isolated_and_no_candidates_give_an_empty_array():
    one = candidate_features(
        np.zeros(1), np.ones(1), np.ones(1), np.array([[1.0, 0.0]]), np.zeros(3), None
    )
    assert one[0, FEATURES.index("isolation_m")] == ISOLATION_CAP
    assert one[0, FEATURES.index("log_gain")] == pytest.approx(math.log(GAIN_FLOOR))
    assert candidate_features(
        np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((0, 2)), np.zeros(3), None
    ).shape == (0, len(FEATURES))


def test_the_scorer_takes_one_weight_per_feature():
    assert LinearScorer(info_gain_weights(0.1))(np.eye(len(FEATURES)))[1] == pytest.approx(-0.1)
    with pytest.raises(ValueError, match="expected 10 weights"):
        LinearScorer([1.0, 2.0])


def test_at_info_gains_weights_the_chooser_drives_exactly_as_info_gain():
    """A whole episode, action for action: the chooser's cropped planning map
    and its features decide as info-gain's full-grid rule does (the
    follower's collision monitor off)."""
    from curiosity_mapper.actors.env import EnvConfig
    from curiosity_mapper.actors.explorer import make_chooser
    from curiosity_mapper.actors.planners import make_planner
    from curiosity_mapper.wiring import make_env

    actions = {}
    for kind in ("info-gain", "chooser"):
        env = make_env(EnvConfig(world="flat:1000", pose_source="truth"))
        policy = (
            make_planner(kind, env)
            if kind == "info-gain"
            else make_chooser(env, LinearScorer(info_gain_weights(0.1)), safety_keep=0.0)
        )
        obs, _ = env.reset(seed=0, options={"start": 0})
        policy.reset()
        taken, done = [], False
        while not done and not policy.finished:
            a = policy(obs)
            taken.append(a)
            obs, _, terminated, truncated, _ = env.step(a)
            done = terminated or truncated
        actions[kind] = np.array(taken)
        env.close()
    np.testing.assert_array_equal(actions["info-gain"], actions["chooser"])
