import numpy as np
import pytest

from curiosity_mapper.actors.rewards import (
    CuriosityReward,
    InfoGainReward,
    NoveltyBuffer,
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


def _sectors_twin(points, pose, count, cap):
    """Plain-Python twin of NoveltyBuffer.sectors."""
    import math

    out = [1.0] * count
    width = 2 * math.pi / count
    for px, py in points:
        dx, dy = px - pose[0], py - pose[1]
        rel = (math.atan2(dy, dx) - pose[2] + width / 2) % (2 * math.pi)
        j = int(rel // width) % count
        out[j] = min(out[j], min(math.hypot(dx, dy) / cap, 1.0))
    return out


def test_novelty_sectors_name_the_nearest_remembered_position_per_direction():
    buf = NoveltyBuffer(50, 1.0, np.random.default_rng(0))
    pose = np.array([1.0, 2.0, np.pi / 2])  # facing +y
    assert (buf.sectors(pose, 8, 5.0) == 1).all()  # nothing remembered: all clear
    for xy in ([1.0, 4.0], [1.0, 3.0], [-1.0, 2.0], [1.0, -10.0]):  # ahead x2, left, far behind
        buf.add(np.array(xy))
    s = buf.sectors(pose, 8, 5.0)
    assert s[0] == pytest.approx(0.2)  # the nearer of the two ahead, 1 m / 5 m
    assert s[2] == pytest.approx(0.4)  # 2 m to the left (counter-clockwise, like the LiDAR)
    assert s[4] == 1.0  # 12 m behind: beyond the cap
    assert s[[1, 3, 5, 6, 7]].tolist() == [1.0] * 5
    rng = np.random.default_rng(5)
    for _ in range(50):
        buf.clear()
        pts = rng.uniform(-6, 6, (int(rng.integers(1, 30)), 2))
        for p in pts:
            buf.add(p)
        pose = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)])
        count = int(rng.integers(1, 17))
        np.testing.assert_allclose(
            buf.sectors(pose, count, 4.0), _sectors_twin(pts, pose, count, 4.0), atol=1e-6
        )
