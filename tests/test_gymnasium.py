"""The env as the Gymnasium and Stable-Baselines3 ecosystems see it."""

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

from curiosity_mapper import ENV_ID


def test_sb3_check_env_passes_without_warnings_on_the_symmetric_box():
    # the module-prefixed id: Gymnasium imports curiosity_mapper itself
    env = gymnasium.make(f"curiosity_mapper:{ENV_ID}", symmetric_actions=True, max_actions=20)
    assert env.action_space == gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
    env.close()


def test_symmetric_speed_maps_onto_the_sigmoid_range():
    env = gymnasium.make(ENV_ID, symmetric_actions=True, max_actions=5)
    env.reset(seed=0)
    obs, *_ = env.step(np.array([-1.0, 0.5], np.float32))
    # the observation keeps the raw outputs the env drove: speed 0, turn 0.5
    np.testing.assert_allclose(obs[83:85], [0.0, 0.5], atol=1e-6)
    obs, *_ = env.step(np.array([1.0, -1.0], np.float32))
    np.testing.assert_allclose(obs[83:85], [1.0, -1.0], atol=1e-6)
    env.close()


@pytest.mark.integration
def test_import_curiosity_mapper_alone_registers_the_id_and_stays_light():
    probe = (
        "import sys, gymnasium, curiosity_mapper\n"
        "heavy = sorted(m for m in ('torch', 'numba') if m in sys.modules)\n"
        f"env = gymnasium.make({ENV_ID!r}, max_actions=3)\n"
        "print(heavy, env.action_space.shape)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True
    )
    assert proc.stdout.strip().splitlines()[-1] == "[] (2,)"
