"""The critic probe: Q along a greedy episode against the return it paid."""

import pytest

from curiosity_mapper.common.spec import EnvironmentSpec
from curiosity_mapper.learner.config import DDPGConfig, ReplayConfig
from curiosity_mapper.learner.learner import Learner, LearnerConfig
from curiosity_mapper.probe import probe


def test_probe_pairs_q_with_the_realised_discounted_return(tmp_path):
    learner = Learner(
        LearnerConfig(
            out=str(tmp_path),
            tensorboard=False,
            ddpg=DDPGConfig(hidden=16),
            replay=ReplayConfig(capacity=1000),
        ),
        EnvironmentSpec(80),
    )
    ckpt = learner.checkpoint()
    doc = probe(ckpt, "env1", start=1, every=1, max_actions=30)
    assert doc["critics"] == 1 and doc["start"] == 1
    steps = doc["steps"]
    assert len(steps) == doc["actions"] <= 30
    for now, nxt in zip(steps, steps[1:], strict=False):  # G_t = r_t + gamma G_{t+1}
        assert now["return"] == pytest.approx(now["reward"] + 0.99 * nxt["return"], abs=2e-3)
    assert steps[-1]["return"] == pytest.approx(steps[-1]["reward"], abs=1e-3)
    assert doc["q_start"] == steps[0]["q"] and 0 <= doc["completeness"] <= 1


def test_probe_refuses_a_policy_file():
    with pytest.raises(ValueError, match="not a training checkpoint"):
        probe("results/policies/curiosity_env1.pt", max_actions=5)
