import numpy as np
import pytest

from curiosity_mapper.actors.rewards import (
    CuriosityReward,
    InfoGainReward,
    OracleReward,
    RewardConfig,
    RewardContext,
    SparseReward,
    make_reward,
)


def ctx(
    x=0.0,
    y=0.0,
    completeness=0.5,
    prev_c=0.4,
    entropy=900.0,
    prev_h=1000.0,
    crashed=False,
    completed=False,
    min_range=2.0,
):
    return RewardContext(
        pose=np.array([x, y, 0.0]),
        ranges=np.full(80, min_range),
        completeness=completeness,
        previous_completeness=prev_c,
        entropy=entropy,
        previous_entropy=prev_h,
        map_cells=1000,
        completed=completed,
        crashed=crashed,
    )


@pytest.mark.parametrize("cls", [SparseReward, OracleReward, InfoGainReward, CuriosityReward])
def test_terminal_cases_are_shared(cls):
    cfg = RewardConfig(completed_bonus=7.0, crash_penalty=-3.0)
    reward = cls(cfg)
    reward.reset(ctx(), np.random.default_rng(0))
    assert reward(ctx(completed=True)) == 7.0
    assert reward(ctx(crashed=True)) == -3.0
    assert reward(ctx(completed=True, crashed=True)) == 7.0  # Eq. 9: completion first


def test_sparse_pays_nothing_in_between():
    assert SparseReward(RewardConfig())(ctx()) == 0.0


def test_oracle_pays_completeness_gain():
    r = OracleReward(RewardConfig(gain_scale=100.0))
    assert r(ctx(completeness=0.52, prev_c=0.50)) == pytest.approx(2.0)


def test_unknown_reward_name():
    with pytest.raises(ValueError, match="curiosity"):
        make_reward("nope")
