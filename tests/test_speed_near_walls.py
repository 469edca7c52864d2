"""experiments/speed_near_walls.py: one logged step per decision of evaluate's episode."""

from __future__ import annotations

import numpy as np
import pytest

from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.evaluate import eval_config_for, make_policy, run_episode
from tests.script_module import ROOT, load_script

POLICY = str(ROOT / "results" / "policies" / "curiosity_general.pt")


def _script():
    return load_script("speed_near_walls")


def test_speeds_are_evaluates_episode_and_refuse_test_worlds():
    from curiosity_mapper.actors.env import ApartmentExploreEnv

    mod = _script()
    near, v = mod.speeds(POLICY, ["flat:100"])
    cfg, _ = eval_config_for(POLICY)
    env = ApartmentExploreEnv(cfg, world="flat:100")
    episode = run_episode(env, make_policy(POLICY, env, 0), start=0, seed=0)
    assert len(near) == len(v) == episode["actions"]  # the same episode, step for step
    assert np.all((v >= 0) & (v <= 1)) and np.all(near > 0)
    row = mod.row("p", near, v)
    assert row.startswith("| p |") and row.endswith(f"| {len(v)} |")
    with pytest.raises(ConfigError):
        mod.speeds(POLICY, ["flat:0"])  # a test flat
