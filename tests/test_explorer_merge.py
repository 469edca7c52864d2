"""The explorer's merged planning grid (ChooserConfig.merge 2): its kernel
against the plain twin, the walls and the unknown it keeps, the crops cut on
it, the file that carries their geometry and an episode driven on it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from curiosity_mapper.actors.env import EnvConfig
from curiosity_mapper.actors.explorer import (
    ChooserConfig,
    load_explorer,
    make_chooser,
    save_explorer,
)
from curiosity_mapper.actors.explorer.planning import (
    MergedGrid,
    merge_counts,
    merge_counts_reference,
)
from curiosity_mapper.actors.explorer.region import (
    CROPS,
    RecordingRule,
    RegionNet,
    TrueOpen,
)
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.wiring import make_env

RULE = {"decay": 0.2, "threshold": 0.5, "tour": 8, "keep_m": 1.0, "tiny": 1.0}


@pytest.mark.parametrize("shape", [(40, 50), (41, 37)])
def test_merge_counts_matches_its_plain_twin(shape):
    rng = np.random.default_rng(shape[0])
    counts = np.zeros((*shape, 2), np.int32)
    counts[..., 1] = rng.integers(0, 4, shape) * (rng.random(shape) < 0.8)
    counts[..., 0] = np.minimum(rng.integers(0, 4, shape), counts[..., 1])
    counts[10:20, 10:20] = (0, 2)  # a patch of seen floor, free blocks whole
    got = merge_counts(counts, 2, 0.25, 0.6)
    np.testing.assert_array_equal(got, merge_counts_reference(counts, 2, 0.25, 0.6))
    assert got.shape == (-(-shape[0] // 2), -(-shape[1] // 2), 2)
    kinds = {tuple(int(v) for v in c) for c in got.reshape(-1, 2)}
    assert kinds == {(0, 0), (0, 1), (1, 1), (1, 2)}  # unknown, free, wall, seen-neither


def test_the_merged_grid_keeps_a_one_cell_wall_and_fills_a_gap_between_beams():
    grid = OccupancyGrid((20, 20), 0.05, (-0.5, 1.0))
    grid.counts[:, :, 1] = 3  # all seen free
    grid.counts[:, 9, 0] = 3  # a wall one cell thick, in column 9
    grid.counts[4, 4, :] = 0  # one cell no beam crossed
    grid.counts[10:12, 12:14, :] = 0  # a block no beam crossed
    grid.counts[14, 14:16, :] = 0  # half of a block unseen
    grid.counts[14:16, 16, :] = 0  # and 3 of 4 cells of the next one
    grid.counts[14, 17, :] = 0
    merged = MergedGrid(grid, 2, 0.25)
    assert merged.resolution == pytest.approx(0.1) and merged.origin == grid.origin
    assert merged.clearance_bias == pytest.approx(0.05)
    occ = merged.hits / np.maximum(merged.visits, 1)
    assert (occ[:, 4] > 0.6).all()  # the wall's blocks are all walls
    assert (occ[:, 5] <= 0.25).all() and (occ[:, 3] <= 0.25).all()
    assert merged.visits[2, 2] == 1 and occ[2, 2] == 0  # the gap between beams: free
    assert merged.visits[5, 6] == 0  # a whole unseen block stays unknown
    assert merged.visits[7, 7] == 1  # half seen free: free
    assert merged.visits[7, 8] == 0  # a quarter seen: unknown
    with pytest.raises(ValueError, match="free_threshold < 0.5"):
        MergedGrid(grid, 2, 0.5)


def test_the_merged_clearance_opens_every_door_the_5_cm_map_opens():
    # a door in a wall two cells thick, at every width from 0.6 to 0.95 m and
    # both phases against the blocks: where the 5 cm planner reaches the far
    # room, the merged one must too
    env = make_env(EnvConfig(world="flat:1002", pose_source="truth"))
    pose = np.array([1.5, 0.5, 0.0])
    opened = 0
    for width in range(12, 20):
        for start in (22, 23):
            grid = OccupancyGrid((60, 60), 0.05, (0.0, 0.0))
            grid.counts[:, :, 1] = 2
            grid.counts[29:31, :, 0] = 2
            grid.counts[29:31, start : start + width, 0] = 0
            reach = []
            for merge in (1, 2):
                view = make_chooser(env, None, merge=merge).planning_map(_merged(grid, merge), pose)
                reach.append(bool(np.isfinite(view.dist[_cell(view, 1.5, 2.5)])))
            assert reach[1] or not reach[0], (width, start)
            opened += reach[0]
    env.close()
    assert 4 <= opened < 16  # the narrowest doors are shut at 5 cm too


def _merged(grid, merge):
    return grid if merge == 1 else MergedGrid(grid, merge, 0.25)


def _cell(view, x, y):
    res, (ox, oy) = view.resolution, view.grid.origin
    return int((y - oy) / res), int((x - ox) / res)


def test_merge_is_1_or_2():
    from curiosity_mapper.actors.explorer.planning import MERGES

    assert MERGES == tuple(CROPS) == (1, 2)  # a crop geometry for every planning grid
    assert ChooserConfig().merge == 1
    with pytest.raises(ConfigError, match=r"merge must be one of \(1, 2\)"):
        ChooserConfig(merge=3)
    from curiosity_mapper.explorer_train import resolve

    with pytest.raises(ConfigError, match="data.merge"):
        resolve("explorer", ["data.merge=4"])
    cfg, _ = resolve("explorer-10cm")
    assert cfg.data.merge == 2


def test_the_collected_crops_and_labels_are_cut_on_the_merged_grid():
    from curiosity_mapper.actors.explorer_collector import collect_episode

    samples = collect_episode(1001, "oracle", 1.0, 0.2, 0.95, merge=2)
    fine, pool, coarse = CROPS[2]
    assert samples["fine"].shape[1:] == (fine, fine)
    assert samples["coarse"].shape[1:] == (3, coarse, coarse)
    assert (samples["coarse"].sum(1) == pool * pool).all()
    assert 0.1 < (samples["area"] > 1.0).mean() < 0.9  # both kinds of candidate
    with pytest.raises(ValueError, match="merge must be one of"):
        collect_episode(1001, "oracle", 1.0, 0.2, 0.95, merge=3)


def test_a_merged_explorer_file_carries_its_crops_and_drives_on_the_10_cm_grid(tmp_path):
    from curiosity_mapper.evaluate import make_policy

    torch.manual_seed(0)
    net = RegionNet(hidden=8, geometry=CROPS[2]).eval()
    path = save_explorer(tmp_path / "e.pt", net, RULE, ChooserConfig(merge=2, replan_every=2), {})
    rule, meta = load_explorer(path)
    assert rule.net.geometry == CROPS[2] and meta["chooser"]["merge"] == 2
    env = make_env(EnvConfig(world="flat:1002", pose_source="truth", completeness_goal=0.9))
    policy = make_policy(str(path), env, 0)
    obs, _ = env.reset(seed=0, options={"start": 0})
    policy.reset()
    assert policy.map_fn().resolution == pytest.approx(0.1)  # planned at 10 cm
    done, info = False, {}
    while not done and not policy.finished:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
    env.close()
    assert not info["crashed"] and info["completeness"] >= 0.9
    assert policy.replans > 10


def test_a_file_from_before_the_merge_reads_as_the_5_cm_one(tmp_path):
    # files written before the merged grid carry neither the crops' geometry
    # nor the chooser's merge and detour fields
    path = save_explorer(tmp_path / "old.pt", RegionNet(8, CROPS[1]), RULE, ChooserConfig(), {})
    blob = torch.load(path, weights_only=False)
    del blob["meta"]["crops"]
    for field in ("merge", "detour"):
        del blob["meta"]["chooser"][field]
    torch.save(blob, path)
    rule, meta = load_explorer(path)
    assert "crops" not in meta and rule.net.geometry == CROPS[1]
    assert meta["chooser"].get("merge", 1) == 1


def test_the_true_judge_labels_the_merged_grid():
    env = make_env(EnvConfig(world="flat:1003", pose_source="truth", completeness_goal=0.95))
    truth = TrueOpen(env, 1.0, merge=2)
    rule = RecordingRule(truth, 0.2, 0.5, truth, CROPS[2])
    policy = make_chooser(env, rule, merge=2)
    obs, _ = env.reset(seed=0, options={"start": 0})
    policy.reset()
    for _ in range(40):
        obs, *_ = env.step(policy(obs))
    merged = policy.map_fn()
    known = merged.visits > 0
    truth.areas(known, [])
    assert list(truth._solid) == [env.pose_source.map().visits.shape]  # on the SLAM grid
    # the unseen floor in m2 is about the 5 cm grid's: the merged cell is 0.01 m2
    fine = env.pose_source.map()
    fine_truth = TrueOpen(env, 1.0)
    fine_truth.areas(fine.visits > 0, [])
    coarse_m2, fine_m2 = truth._last[2].sum(), fine_truth._last[2].sum()
    assert fine_m2 > 5.0 and abs(coarse_m2 / fine_m2 - 1) < 0.15
    env.close()
    assert len(rule.samples()["area"]) > 0
