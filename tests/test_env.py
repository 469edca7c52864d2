import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig
from curiosity_mapper.actors.policies import WanderPolicy
from curiosity_mapper.wiring import ENV_ID


def test_check_env_passes():
    check_env(ApartmentExploreEnv(), skip_render_check=False)


def test_registered_namespaced_versioned_id():
    env = gym.make(ENV_ID, world="env2", reward="oracle")
    obs, info = env.reset(seed=0)
    assert info["world"] == "env2" and obs.shape == (87,)
    env.close()
    env = gym.make(ENV_ID, world="env1", pose_source="rbpf", max_actions=3)
    _, info = env.reset(seed=0)  # the SLAM filter in this process, wired in by the application
    assert type(env.unwrapped.pose_source).__name__ == "RbpfPoseSource"
    env.close()


def test_observation_layout_follows_eq8():
    env = ApartmentExploreEnv()
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    np.testing.assert_allclose(obs[:80], env.sim.ranges, rtol=1e-6)
    np.testing.assert_allclose(obs[80:83], info["pose_estimate"], atol=1e-5)
    assert (obs[83:85] == 0).all()  # no previous action yet
    assert obs[85] == pytest.approx(1 - info["completeness"], abs=1e-6)
    assert obs[86] == 1.0
    obs, *_ = env.step(np.array([0.5, -0.25]))
    np.testing.assert_allclose(obs[83:85], [0.5, -0.25])
    assert obs[86] == pytest.approx(499 / 500)


def test_truncated_after_max_actions_not_terminated():
    env = ApartmentExploreEnv(max_actions=20)
    env.reset(seed=0)
    for _ in range(20):
        _, _, terminated, truncated, info = env.step(np.array([0.0, 0.3]))  # spin in place
    assert not terminated and truncated and info["actions"] == 20


def test_crash_terminates_with_the_penalty():
    env = ApartmentExploreEnv(EnvConfig())
    env.reset(seed=0)
    for _ in range(100):
        _, reward, terminated, truncated, info = env.step(
            np.array([1.0, 0.0])
        )  # straight at a wall
        if terminated:
            break
    assert terminated and info["crashed"] and reward == env.cfg.rewards.crash_penalty
    assert env.sim.ranges.min() <= 0.2


def test_completion_terminates_with_the_bonus():
    env = ApartmentExploreEnv(completeness_goal=0.5)
    obs, _ = env.reset(seed=0)
    policy = WanderPolicy(seed=0)
    for _ in range(500):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break
    assert terminated and not info["crashed"] and info["completeness"] >= 0.5
    assert reward == env.cfg.rewards.completed_bonus


def test_seeded_episodes_repeat_exactly():
    def run(seed):
        env = ApartmentExploreEnv(start="random")
        obs, _ = env.reset(seed=seed)
        trace = [obs]
        for i in range(30):
            obs, *_ = env.step(np.array([0.6, np.sin(i)]))
            trace.append(obs)
        return np.array(trace)

    assert np.array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_start_and_world_options():
    env = ApartmentExploreEnv(start="random")
    seen = {env.reset(seed=s)[1]["start"] for s in range(20)}
    assert seen == {0, 1, 2, 3}
    _, info = env.reset(seed=0, options={"start": 2, "world": "env3"})
    assert info["start"] == 2 and info["world"] == "env3"
    np.testing.assert_allclose(info["pose"][:2], env.world.starts[2][:2])
    assert np.cos(info["pose"][2] - env.world.starts[2][2]) == pytest.approx(1.0)
    _, info = env.reset(options={"world": "procedural:5"})
    assert info["world"] == "procedural:5"
    with pytest.raises(ValueError):
        env.reset(options={"start": 9})
    with pytest.raises(ValueError):
        ApartmentExploreEnv(start="middle")


@pytest.mark.parametrize(
    "bad, says",
    [
        ({"start": "middle"}, "start"),
        ({"frontier_cap": 0.0}, "frontier_cap"),
        ({"map_crop": -1}, "--map-crop"),
        ({"frontier_field": -2}, "frontier_field"),
        ({"frontier_clearance": -0.1}, "--frontier-clearance"),
        ({"explored_stop": -1}, "explored_stop"),
    ],
)
def test_the_env_config_is_checked_in_one_place_whatever_built_it(bad, says):
    cfg = EnvConfig(**bad)  # a dataclass takes anything; the check says what is wrong
    with pytest.raises(ValueError, match=says):
        cfg.check()
    with pytest.raises(ValueError, match=says):
        ApartmentExploreEnv(cfg)


def test_info_carries_truth_length_completeness_crash():
    env = ApartmentExploreEnv()
    env.reset(seed=1)
    _, _, _, _, info = env.step(np.array([1.0, 0.0]))
    assert set(info) >= {"pose", "trajectory_length", "completeness", "crashed"}
    assert info["trajectory_length"] == pytest.approx(0.2)


def test_render_and_png(tmp_path):
    env = ApartmentExploreEnv(render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    policy = WanderPolicy(seed=1)
    for _ in range(60):
        obs, *_ = env.step(policy(obs))
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert len(np.unique(img.reshape(-1, 3), axis=0)) >= 5  # walls, floor, map, path, robot
    env.save_png(tmp_path / "ep.png")
    assert (tmp_path / "ep.png").stat().st_size > 10_000


@pytest.mark.parametrize("reward", ["curiosity", "sparse", "oracle", "infogain"])
def test_every_reward_runs_in_the_env(reward):
    env = ApartmentExploreEnv(EnvConfig(reward=reward))
    obs, _ = env.reset(seed=0)
    policy = WanderPolicy(seed=0)
    rewards = []
    for _ in range(50):
        obs, r, term, trunc, _ = env.step(policy(obs))
        rewards.append(r)
        if term or trunc:
            break
    assert np.isfinite(rewards).all()
    if reward in ("oracle", "infogain", "curiosity"):
        assert sum(rewards) > 0


def test_explored_stop_ends_the_episode_after_n_actions_without_a_reachable_frontier():
    """With ``explored_stop`` N the episode ends (terminated, ``info["explored"]``)
    exactly when the env's frontier map has had no reachable frontier for the
    last N actions; off (0) nothing changes."""
    import math

    from conftest import box_world

    # A closed 5 x 4 m room seen whole from its middle: nothing is left to
    # explore from the first scan on, so spinning in place ends at action N.
    env = ApartmentExploreEnv(world=box_world(100, 80), explored_stop=5, completeness_goal=1.0)
    env.reset(seed=0)
    for t in range(1, 6):
        _, _, term, trunc, info = env.step(np.array([0.0, 1.0]))
        assert math.isinf(env.frontiers.cost)
        assert info["explored"] == term == (t == 5) and not trunc and not info["crashed"]
    off = ApartmentExploreEnv(world=box_world(100, 80), completeness_goal=1.0, max_actions=8)
    off.reset(seed=0)
    for _ in range(7):
        _, _, term, trunc, info = off.step(np.array([0.0, 1.0]))
        assert not (term or trunc) and "explored" not in info
    # In a flat the counter follows the cost: explored iff the last N costs were inf.
    n = 3
    flat = ApartmentExploreEnv(world="flat:101", explored_stop=n, completeness_goal=1.0)
    obs, _ = flat.reset(seed=2)
    policy, costs = WanderPolicy(seed=4), []
    for _ in range(300):
        obs, _, term, trunc, info = flat.step(policy(obs))
        costs.append(flat.frontiers.cost)
        recent = costs[-n:]
        want = len(recent) == n and all(math.isinf(c) for c in recent) and not info["crashed"]
        assert info["explored"] == want
        if term or trunc:
            break
    assert any(math.isfinite(c) for c in costs)  # a flat has frontiers to reach at first
    with pytest.raises(ValueError, match="explored_stop"):
        ApartmentExploreEnv(explored_stop=-1)
