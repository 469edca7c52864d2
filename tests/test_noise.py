"""Exploration noise: OU on the actions, adaptive parameter noise on the weights."""

import numpy as np
import pytest
import torch

from curiosity_mapper.actors.noise import (
    ActionNoise,
    NoiseConfig,
    OUNoise,
    ParameterNoise,
    make_exploration,
)
from curiosity_mapper.common.policy import Actor
from curiosity_mapper.common.spec import EnvironmentSpec


def _actor(seed: int = 0, hidden: int = 64) -> Actor:
    torch.manual_seed(seed)
    return Actor(87, hidden, 3, EnvironmentSpec(80).scale()).eval()


def _observations(n: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0, 3, (n, 87)).astype(np.float32)


def test_ou_stationary_spread_matches_theory():
    cfg = NoiseConfig(theta=0.15, sigma=0.1)
    ou = OUNoise(cfg, 2, np.random.default_rng(0))
    draws = np.array([ou() for _ in range(40_000)])[2000:]
    expected = cfg.sigma / np.sqrt(2 * cfg.theta - cfg.theta**2)  # discrete-time AR(1)
    assert draws.std(axis=0) == pytest.approx([expected, expected], rel=0.1)
    lag1 = np.corrcoef(draws[:-1, 0], draws[1:, 0])[0, 1]
    assert lag1 == pytest.approx(1 - cfg.theta, abs=0.02)


def test_action_noise_is_the_clean_action_plus_ou():
    actor, obs = _actor(), _observations(1)[0]
    noise = ActionNoise(NoiseConfig(), np.random.default_rng(3))
    twin = OUNoise(NoiseConfig(), 2, np.random.default_rng(3))
    noise.reset(actor)
    with torch.no_grad():
        clean = actor(torch.as_tensor(obs)[None])[0].numpy()
    for _ in range(5):
        np.testing.assert_allclose(noise.act(actor, obs), clean + twin(), rtol=1e-6)


def test_parameter_noise_adapts_to_the_target_distance():
    actor, obs = _actor(), _observations(3000)
    for delta in (0.05, 0.3):
        cfg = NoiseConfig(kind="param", param_delta=delta, param_sigma=0.01)
        noise = ParameterNoise(cfg, np.random.default_rng(0))
        noise.reset(actor)
        distances = []
        for i, o in enumerate(obs):
            if i % 300 == 0:
                noise.reset(actor)  # new episode, new direction
            noise.act(actor, o)
            if i >= 1500 and i % cfg.param_adapt_every == 0:
                distances.append(noise.distance)
        assert np.median(distances) == pytest.approx(delta, rel=0.35), delta


def test_parameter_noise_is_one_consistent_policy_per_episode():
    """Within an episode the same state gets the same action (state-dependent,
    not per-step noise); a new episode draws another perturbation; the clean
    network is never touched."""
    actor, obs = _actor(), _observations(4)
    before = [p.detach().clone() for p in actor.parameters()]
    cfg = NoiseConfig(kind="param", param_sigma=0.2, param_adapt_every=10_000)
    noise = ParameterNoise(cfg, np.random.default_rng(0))
    noise.reset(actor)
    first = [noise.act(actor, o) for o in obs]
    again = [noise.act(actor, o) for o in obs]
    np.testing.assert_array_equal(first, again)
    with torch.no_grad():
        clean = actor(torch.as_tensor(obs)).numpy()
    assert np.abs(np.array(first) - clean).max() > 1e-3
    noise.reset(actor)
    assert np.abs(np.array([noise.act(actor, o) for o in obs]) - np.array(first)).max() > 1e-3
    for p, q in zip(actor.parameters(), before, strict=True):
        assert torch.equal(p, q)


def test_new_weights_keep_the_episode_perturbation():
    """After a weight swap the perturbed net is new weights + the same sigma * eps."""
    actor, obs = _actor(0), _observations(8)
    cfg = NoiseConfig(kind="param", param_sigma=0.1, param_adapt_every=10_000)
    noise = ParameterNoise(cfg, np.random.default_rng(0))
    noise.reset(actor)
    eps = [e.clone() for e in noise.eps]
    actor.load_state_dict(_actor(5).state_dict())
    noise.weights_changed(actor)
    for clean, noisy, e in zip(actor.parameters(), noise.perturbed.parameters(), eps, strict=True):
        torch.testing.assert_close(noisy, clean + cfg.param_sigma * e)
    assert noise.act(actor, obs[0]).shape == (2,)


def test_param_plus_ou_adds_action_noise_on_top():
    actor, obs = _actor(), _observations(1)[0]
    cfg = NoiseConfig(kind="param+ou", param_adapt_every=10_000)
    noise = make_exploration(cfg, np.random.default_rng(0))
    noise.reset(actor)
    a, b = noise.act(actor, obs), noise.act(actor, obs)
    assert np.abs(a - b).max() > 1e-4  # the OU part moves, the perturbed net does not


def test_anneal_schedule_falls_linearly_to_the_final_scale():
    cfg = NoiseConfig(decay_until_version=100, final_scale=0.2)
    assert [round(cfg.scale(v), 3) for v in (0, 50, 100, 10_000)] == [1.0, 0.6, 0.2, 0.2]
    assert NoiseConfig(decay_until_version=0).scale(10_000) == 1.0  # 0: constant


def test_annealed_ou_is_the_scaled_ou():
    actor, obs = _actor(), _observations(1)[0]
    cfg = NoiseConfig(kind="ou", decay_until_version=100, final_scale=0.25)
    noise = ActionNoise(cfg, np.random.default_rng(3))
    twin = OUNoise(cfg, 2, np.random.default_rng(3))
    noise.reset(actor, version=50)
    with torch.no_grad():
        clean = actor(torch.as_tensor(obs)[None])[0].numpy()
    for _ in range(5):
        np.testing.assert_allclose(noise.act(actor, obs), clean + 0.625 * twin(), rtol=1e-6)
    assert noise.stats() == {"scale": 0.625}


def test_annealed_parameter_noise_is_the_noise_with_the_scaled_distance():
    """Past the anneal, parameter noise with target 0.3 x 0.2 behaves exactly like
    constant parameter noise with target 0.06 (same draws, same adaptation)."""
    actor, obs = _actor(), _observations(1000)
    annealed = NoiseConfig(
        kind="param", param_delta=0.3, param_sigma=0.01, decay_until_version=10, final_scale=0.2
    )
    twin_cfg = NoiseConfig(kind="param", param_delta=0.3 * 0.2, param_sigma=0.01)
    noise = ParameterNoise(annealed, np.random.default_rng(0))
    twin = ParameterNoise(twin_cfg, np.random.default_rng(0))
    for i, o in enumerate(obs):
        if i % 300 == 0:
            noise.reset(actor, version=10)
            twin.reset(actor)
        np.testing.assert_array_equal(noise.act(actor, o), twin.act(actor, o))
    assert noise.sigma == twin.sigma and noise.stats()["scale"] == 0.2
    # Before the anneal ends the target is larger, so the perturbation grows larger.
    early = ParameterNoise(annealed, np.random.default_rng(0))
    for i, o in enumerate(obs):
        if i % 300 == 0:
            early.reset(actor, version=0)
        early.act(actor, o)
    assert early.sigma > 1.5 * noise.sigma


def test_noise_config_rejects_nonsense():
    for bad in (
        {"kind": "gauss"},
        {"sigma": -1.0},
        {"param_delta": 0.0},
        {"param_adapt_factor": 1.0},
        {"param_adapt_every": 0},
        {"decay_until_version": -1},
        {"final_scale": 0.0},
        {"final_scale": 1.5},
    ):
        with pytest.raises(ValueError):
            NoiseConfig(**bad)
