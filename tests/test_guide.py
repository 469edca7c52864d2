"""Guided exploration: when the frontier explorer takes over, when it hands
back, how the guidance fades, and the episode log that records it."""

import csv

import numpy as np
import pytest

from curiosity_mapper.actors.env import ApartmentExploreEnv
from curiosity_mapper.actors.guide import Guide, GuideConfig, frontier_guide
from curiosity_mapper.common.runs import read_episodes
from curiosity_mapper.learner.metrics import EPISODE_FIELDS, EpisodeLog, plot_curves


class _Explorer:
    """Always drives straight ahead; counts its resets."""

    def __init__(self) -> None:
        self.finished, self.resets, self.calls = False, 0, 0

    def reset(self) -> None:
        self.resets += 1

    def __call__(self, obs):
        self.calls += 1
        return np.array([1.0, 0.0], np.float32)


def _guide(**kw) -> tuple[Guide, _Explorer]:
    explorer = _Explorer()
    cfg = GuideConfig(**{"kind": "frontier", "patience": 5, "min_gain": 0.01, **kw})
    return Guide(cfg, explorer, np.random.default_rng(0)), explorer


def test_takes_over_after_patience_actions_without_gain_and_hands_back_on_gain():
    guide, explorer = _guide(handback_gain=0.1, duration=50)
    assert guide.reset(0.2, 0)  # armed: probability 1 in the first episode
    comp = 0.2
    for _ in range(4):  # 4 stalled actions: not yet
        assert guide.act(None) is None
        guide.observe(comp)
    guide.observe(comp + 0.005)  # the 5th: the map grew by less than min_gain
    assert guide.driving and explorer.resets == 1 and guide.handovers == 1
    taken = comp + 0.005
    for i in range(3):
        np.testing.assert_array_equal(guide.act(None), [1.0, 0.0])
        guide.observe(taken + 0.03 * (i + 1))  # +0.03, +0.06, +0.09: not yet
    assert guide.driving
    assert guide.act(None) is not None
    guide.observe(taken + 0.1)
    assert not guide.driving and guide.actions == 4
    # A fresh window: the policy gets `patience` actions again before the next hand-over.
    for _ in range(4):
        assert guide.act(None) is None
        guide.observe(taken + 0.1)
    assert not guide.driving
    guide.observe(taken + 0.1)
    assert guide.driving and guide.handovers == 2


def test_steady_progress_never_triggers_and_duration_ends_a_hand_over():
    guide, _ = _guide(duration=3)
    guide.reset(0.0, 0)
    for t in range(50):  # the map grows 0.3 % per action: 1.5 % per 5 actions
        guide.observe(0.003 * (t + 1))
    assert not guide.driving and guide.handovers == 0
    for _ in range(6):
        guide.observe(0.15)
    assert guide.driving
    for _ in range(3):
        assert guide.act(None) is not None
        guide.observe(0.15)
    assert not guide.driving and guide.actions == 3


def test_finished_explorer_gives_the_wheels_back():
    guide, explorer = _guide()
    guide.reset(0.5, 0)
    for _ in range(6):
        guide.observe(0.5)
    assert guide.driving
    explorer.finished = True
    assert guide.act(None) is None and not guide.driving and guide.actions == 0


def test_guidance_fades_linearly_over_policy_versions():
    guide, _ = _guide(until_version=10, probability=0.8)
    assert [round(guide.arm_probability(v), 3) for v in (0, 5, 9, 10, 50)] == [
        0.8,
        0.4,
        0.08,
        0.0,
        0.0,
    ]
    assert not any(guide.reset(0.0, v) for v in range(10, 2000))
    off, _ = _guide(kind="none")
    assert off.arm_probability(0) == 0.0 and not off.reset(0.0, 0)
    for _ in range(20):
        off.observe(0.0)
    assert not off.driving  # never armed: never drives
    # Over many episodes, the armed share follows the schedule.
    g = Guide(GuideConfig(kind="frontier", until_version=4), _Explorer(), np.random.default_rng(0))
    shares = [[g.reset(0.0, v) for v in range(4)] for _ in range(400)]
    np.testing.assert_allclose(np.mean(shares, axis=0), [1.0, 0.75, 0.5, 0.25], atol=0.06)


@pytest.mark.parametrize(
    "bad",
    [
        {"kind": "oracle"},
        {"until_version": -1},
        {"probability": 1.5},
        {"patience": 0},
        {"duration": 0},
        {"handback_gain": 0.0},
        {"min_gain": -0.1},
    ],
)
def test_bad_guide_config_is_refused(bad):
    with pytest.raises(ValueError, match="guide"):
        GuideConfig(**bad)


def test_frontier_guide_gets_a_stuck_robot_out_of_its_room():
    """A policy that only spins on the spot maps the start room and no more; with
    the guide, the frontier explorer drives it on and the map grows far beyond."""
    spin = np.array([0.0, 1.0], np.float32)

    def episode(with_guide: bool) -> tuple[float, int]:
        env = ApartmentExploreEnv(world="env1", pose_source="truth", max_actions=150)
        cfg = GuideConfig(kind="frontier" if with_guide else "none", patience=20)
        guide = frontier_guide(cfg, env, np.random.default_rng(0))
        obs, info = env.reset(seed=0)
        guide.reset(info["completeness"], 0)
        done = False
        while not done:
            action = guide.act(obs)
            obs, _, terminated, truncated, info = env.step(spin if action is None else action)
            guide.observe(info["completeness"])
            done = terminated or truncated
        env.close()
        assert not info["crashed"]
        return info["final_completeness"], guide.actions

    alone, none_guided = episode(False)
    guided, guided_actions = episode(True)
    assert none_guided == 0 and guided_actions > 20
    assert guided > alone + 0.15, (alone, guided)


def test_episode_log_records_guided_actions_and_reads_older_files(tmp_path):
    row = {
        "wall_s": 1.0,
        "actor": "a",
        "episode": 1,
        "completeness": 0.5,
        "actions": 10,
        "length_m": 2.0,
        "return": 3.0,
        "crashed": False,
        "policy_version": 1,
        "world": "env1",
        "start": 0,
        "env_steps": 10,
    }
    log = EpisodeLog(tmp_path / "episodes.csv")
    log.add({**row, "guided_actions": 7})
    log.close()
    assert read_episodes(tmp_path / "episodes.csv")[0]["guided_actions"] == 7
    # A file written before the column existed: read as 0, appended under its own header.
    old = tmp_path / "old.csv"
    with open(old, "w", newline="") as fh:
        w = csv.DictWriter(fh, [f for f in EPISODE_FIELDS if f != "guided_actions"])
        w.writeheader()
        w.writerow(row)
    log = EpisodeLog(old)
    log.add({**row, "episode": 2, "guided_actions": 3})
    log.close()
    rows = read_episodes(old)
    assert [r["guided_actions"] for r in rows] == [0, 0]
    assert [r["episode"] for r in rows] == [1, 2]
    assert plot_curves(rows + [{**row, "guided_actions": 4}], tmp_path / "c.png").is_file()


def test_a_map_out_of_reach_hands_the_wheels_back_instead_of_killing_the_actor():
    """The netns fault test's actor died this way: its SLAM link was cut while
    the guide drove, and the frontier explorer's map request raised."""
    from curiosity_mapper.actors.frontier import FrontierExplorer
    from curiosity_mapper.slam_service.client import SlamSessionLost

    def unreachable_map():
        raise SlamSessionLost("SLAM service 's0' did not answer slam.map within 30.0 s")

    env = ApartmentExploreEnv(world="env1")
    obs, _ = env.reset(seed=0)
    cfg = GuideConfig(kind="frontier", patience=2, min_gain=0.01)
    guide = Guide(cfg, FrontierExplorer(unreachable_map), np.random.default_rng(0))
    assert guide.reset(0.2, 0)
    for _ in range(2):  # stalled: the guide takes over
        assert guide.act(obs) is None
        guide.observe(0.2)
    assert guide.driving
    assert guide.act(obs) is None  # no map: the policy acts, nothing raised
    assert not guide.driving and not guide.armed and guide.lost == 1
    for _ in range(5):  # and it stays the policy's for the rest of the episode
        guide.observe(0.2)
        assert guide.act(obs) is None
    assert guide.reset(0.2, 0) and guide.lost == 1  # the next episode may be guided again
    env.close()
