"""The learned explorer's region model, rule and file: the rule is info-gain's
until the model judges a frontier a dead end, the crops and the label are
what they say, and evaluate, compare and the ROS 2 node load the file like
any policy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from curiosity_mapper.actors.explorer import (
    FEATURES,
    LinearScorer,
    RegionNet,
    RegionRule,
    explorer_digest,
    info_gain_weights,
    is_explorer_file,
    load_explorer,
    make_chooser,
    save_explorer,
)
from curiosity_mapper.actors.explorer.chooser import ChooserConfig
from curiosity_mapper.actors.explorer.region import (
    COARSE,
    FINE,
    FREE,
    POOL,
    UNKNOWN,
    WALL,
    block_counts,
    coarse_crops,
    fine_crops,
    map_codes,
    unseen_area,
    world_solid_on,
)
from curiosity_mapper.common.errors import PolicyFileError

RULE = {"decay": 0.2, "threshold": 0.5, "tour": 0, "keep_m": 0.0, "tiny": 1.0}


def _phi(seed: int, n: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    phi = rng.normal(size=(n, len(FEATURES)))
    phi[:, FEATURES.index("path_m")] = rng.uniform(0.5, 9.0, n)
    return phi


class _View:
    """What the rule reads of a planning map: known and wall cells."""

    def __init__(self, shape=(120, 140)) -> None:
        self.known = np.zeros(shape, bool)
        self.known[20:100, 20:120] = True
        self.walls = np.zeros(shape, bool)
        self.walls[20, 20:120] = True


def _net_saying(logit: float) -> RegionNet:
    """A real net whose every answer is ``logit`` (its last layer's bias)."""
    net = RegionNet(hidden=8)
    with torch.no_grad():
        net.head[-1].weight.zero_()
        net.head[-1].bias.fill_(logit)
    return net.eval()


def test_without_a_dead_end_the_rule_is_info_gain_per_metre():
    phi = _phi(0)
    view, goals = _View(), [(50, 30 + 10 * i) for i in range(len(phi))]
    expected = LinearScorer(info_gain_weights(0.2))(phi)
    np.testing.assert_allclose(RegionRule(None, 0.2, 0.5)(phi, view, goals), expected)
    np.testing.assert_allclose(RegionRule(_net_saying(8.0), 0.2, 0.5)(phi, view, goals), expected)


def test_dead_ends_come_after_every_open_frontier_nearest_first():
    phi = _phi(1)
    view, goals = _View(), [(50, 30 + 10 * i) for i in range(len(phi))]
    rule = RegionRule(_net_saying(-8.0), 0.2, 0.5)  # every frontier a dead end
    order = np.argsort(-rule(phi, view, goals))
    np.testing.assert_array_equal(order, np.argsort(phi[:, FEATURES.index("path_m")]))
    assert rule.last_open.shape == (len(phi),) and (rule.last_open < 0.01).all()


def test_the_crops_are_centred_on_the_goal_and_count_the_blocks():
    codes = map_codes(_View().known, _View().walls)
    assert codes[50, 50] == FREE and codes[20, 50] == WALL and codes[5, 5] == UNKNOWN
    fine = fine_crops(codes, [(50, 60), (2, 3)])
    assert fine.shape == (2, FINE, FINE)
    np.testing.assert_array_equal(fine[0], codes[50 - FINE // 2 : 50 + FINE // 2, 28:92])
    assert fine[1, : FINE // 2 - 2].max() == UNKNOWN  # beyond the grid: unknown
    counts = block_counts(codes)
    assert (counts.sum(0) == POOL * POOL).all()
    assert counts[WALL, 20 // POOL, 30 // POOL] == POOL  # one wall row in that block
    coarse = coarse_crops(codes, [(50, 60)])
    assert coarse.shape == (1, 3, COARSE, COARSE) and (coarse.sum(1) == POOL * POOL).all()
    _, hp, wp = counts.shape  # the whole grid fits: 24 x 28 blocks
    y0, x0 = COARSE // 2 - 50 // POOL, COARSE // 2 - 60 // POOL  # where block (0, 0) lands
    np.testing.assert_array_equal(coarse[0, :, y0 : y0 + hp, x0 : x0 + wp], counts)
    assert (coarse[0, UNKNOWN, :y0] == POOL * POOL).all()  # beyond the grid: unknown


def test_the_net_reads_its_crops_as_one_hot_planes_bit_for_bit():
    # RegionNet looks the planes up instead of one_hot(...).permute(...).float():
    # the same values and strides, so the logits and a training step's
    # gradients are the plain form's exactly (rotated crops included).
    torch.manual_seed(0)
    net = RegionNet(hidden=8)
    rng = np.random.default_rng(1)
    fine = torch.from_numpy(rng.integers(0, 3, (5, FINE, FINE)).astype(np.uint8))
    coarse = torch.from_numpy(rng.integers(0, 26, (5, 3, COARSE, COARSE)).astype(np.uint8))
    phi = torch.from_numpy(rng.normal(size=(5, len(FEATURES))).astype(np.float32))

    def plain(f, c, p):
        x = torch.nn.functional.one_hot(f.long(), 3).permute(0, 3, 1, 2).float()
        parts = [net.fine(x).flatten(1), net.coarse(c.float() / (POOL * POOL)).flatten(1)]
        return net.head(torch.cat([*parts, p.float() / net.scale * net.seen], 1)).squeeze(1)

    f, c = torch.rot90(fine, 1, (1, 2)), torch.rot90(coarse, 1, (2, 3))
    grads = []
    for forward in (plain, net):
        net.zero_grad()
        logits = forward(f, c, phi)
        logits.sum().backward()
        grads.append((logits.detach(), [q.grad.clone() for q in net.parameters()]))
    assert torch.equal(grads[0][0], grads[1][0])
    assert all(torch.equal(a, b) for a, b in zip(grads[0][1], grads[1][1], strict=True))


def test_the_true_judge_labels_one_map_once_however_often_it_is_asked(monkeypatch):
    from types import SimpleNamespace

    from curiosity_mapper.actors.explorer import region
    from curiosity_mapper.common.occupancy import OccupancyGrid
    from tests.conftest import box_world

    world = box_world(60, 40)
    grid = OccupancyGrid(world.shape, world.resolution, world.origin)
    env = SimpleNamespace(world=world, pose_source=SimpleNamespace(map=lambda: grid))
    known = np.zeros(world.shape, bool)
    known[:, :30] = True
    goals = [(20, 29), (20, 10)]
    expected = unseen_area(known, world.solid.astype(bool), goals, 0.05)
    calls = []
    label = region.label_frontiers
    monkeypatch.setattr(region, "label_frontiers", lambda m: calls.append(1) or label(m))
    truth = region.TrueOpen(env, tiny=1.0)
    first = truth.areas(known, goals)
    again = truth.p_open(region.map_codes(known, np.zeros_like(known)), goals, None)
    assert len(calls) == 1 and first[0] > 1.0 and again.tolist() == [1.0, 0.0]
    np.testing.assert_array_equal(first, expected)
    known[:, 30:40] = True  # the map grew: labelled again
    assert truth.areas(known, goals)[0] == 0.0 and len(calls) == 2


def test_the_label_is_the_unseen_floor_a_goal_reaches_into():
    known = np.zeros((40, 60), bool)
    known[:, :30] = True  # the seen half
    solid = np.zeros_like(known)
    solid[:, 45] = True  # a wall splits the unseen half: 15 and 14 columns
    area = unseen_area(known, solid, [(20, 29), (20, 10)], 0.05)
    assert area[0] == pytest.approx(40 * 15 * 0.0025)  # the part next to the goal only
    assert area[1] == 0.0  # nothing unseen within its window


def test_the_world_is_laid_on_a_grid_with_a_margin():
    from curiosity_mapper.common.occupancy import OccupancyGrid
    from curiosity_mapper.common.world import FREE as WORLD_FREE
    from curiosity_mapper.common.world import World

    cells = np.full((30, 40), WORLD_FREE, np.int8)
    world = World("box", cells, 0.05, (1.0, 2.0), [(1.5, 2.5, 0.0)])
    world.solid[5, 7] = True
    grid = OccupancyGrid((50, 70), 0.05, (0.5, 1.5))  # 10 cells of margin each side
    solid = world_solid_on(world, grid)
    assert solid.shape == (50, 70) and solid[15, 17] and not solid[15, 18]
    assert solid[:10].all() and solid[:, :10].all() and not solid[10:40, 10:50].sum() > 1


def test_the_file_round_trips_and_refuses_what_is_not_one(tmp_path):
    torch.manual_seed(0)
    net = RegionNet(hidden=8).eval()
    path = save_explorer(tmp_path / "e.pt", net, RULE, ChooserConfig(), {"config": "explorer"})
    assert is_explorer_file(path)
    rule, meta = load_explorer(path)
    assert meta["kind"] == "explorer" and meta["config"] == "explorer" and meta["rule"] == RULE
    assert meta["features"] == list(FEATURES) and meta["chooser"]["replan_every"] == 5
    phi, view = _phi(2), _View()
    goals = [(40, 25 + 9 * i) for i in range(len(phi))]
    codes = map_codes(view.known, view.walls)
    np.testing.assert_allclose(rule.net.p_open(codes, goals, phi), net.p_open(codes, goals, phi))
    assert (rule.decay, rule.threshold) == (0.2, 0.5)
    with pytest.raises(ValueError, match="rule"):
        save_explorer(tmp_path / "bad.pt", net, {"decay": 0.2}, ChooserConfig(), {})
    blob = torch.load(path, weights_only=False)
    blob["meta"]["features"] = ["log_gain"]
    torch.save(blob, tmp_path / "features.pt")
    with pytest.raises(PolicyFileError, match="trained on the features"):
        load_explorer(tmp_path / "features.pt")
    blob["meta"]["features"] = list(FEATURES)
    del blob["meta"]["rule"]["keep_m"]  # a format 3 file from before the tour kept its goal
    torch.save(blob, tmp_path / "no_keep.pt")
    with pytest.raises(PolicyFileError, match="keep_m.*train it again"):
        load_explorer(tmp_path / "no_keep.pt")
    blob["format"] = "curiosity-mapper-explorer/1"
    torch.save(blob, tmp_path / "old.pt")
    with pytest.raises(PolicyFileError, match="this version reads"):
        load_explorer(tmp_path / "old.pt")
    (tmp_path / "junk.pt").write_bytes(b"not torch")
    assert not is_explorer_file(tmp_path / "junk.pt")
    with pytest.raises(PolicyFileError, match="not a curiosity-mapper explorer"):
        load_explorer(tmp_path / "junk.pt")


def test_evaluate_compare_and_the_digest_take_an_explorer_file(tmp_path):
    from curiosity_mapper.actors.env import EnvConfig
    from curiosity_mapper.actors.planners import planner_config
    from curiosity_mapper.compare import resolve_policy
    from curiosity_mapper.evaluate import eval_config_for, is_actor_file, make_policy
    from curiosity_mapper.wiring import make_env

    torch.manual_seed(1)
    net = RegionNet(hidden=8).eval()
    ig = planner_config("info-gain")
    cfg = ChooserConfig(replan_every=ig.replan_every, min_frontier_size=ig.min_frontier_size)
    path = save_explorer(tmp_path / "explorer.pt", net, RULE, cfg, {})
    assert not is_actor_file(str(path)) and eval_config_for(str(path))[0].completeness_goal == 0.99
    ref = resolve_policy(str(path))
    assert (ref.kind, ref.label) == ("explorer", "explorer")
    env = make_env(EnvConfig(world="flat:1000", pose_source="truth"))
    actions = {}
    for kind in ("file", "chooser"):
        policy = (
            make_policy(str(path), env, 0)
            if kind == "file"
            else make_chooser(env, RegionRule(net, RULE["decay"], RULE["threshold"]))
        )
        obs, _ = env.reset(seed=0, options={"start": 0})
        policy.reset()
        taken = []
        for _ in range(50):
            taken.append(policy(obs))
            obs, *_ = env.step(taken[-1])
        actions[kind] = np.array(taken)
    env.close()
    np.testing.assert_array_equal(actions["file"], actions["chooser"])
    before = explorer_digest(path)
    save_explorer(path, net, {**RULE, "threshold": 0.6}, cfg, {})
    assert explorer_digest(path) != before  # another file: its cached results do not apply


def test_asking_the_model_in_the_rules_order_picks_what_asking_about_all_would():
    from curiosity_mapper.actors.explorer.region import LAST, map_codes

    view = _View()
    codes = map_codes(view.known, view.walls)
    for seed in range(6):
        torch.manual_seed(seed)
        net = RegionNet(hidden=8).eval()
        with torch.no_grad():
            net.head[-1].bias.fill_(float(seed) - 3.0)  # from mostly closed to mostly open
        phi = _phi(10 + seed, n=9)
        goals = [(30 + 7 * i, 25 + 9 * i) for i in range(len(phi))]
        rule = RegionRule(net, 0.2, 0.5)
        lazy = rule(phi, view, goals)
        p_all = net.p_open(codes, goals, phi)
        path = phi[:, FEATURES.index("path_m")]
        full = np.where(p_all < 0.5, LAST - path, phi[:, 0] - 0.2 * path)
        assert int(np.argmax(lazy)) == int(np.argmax(full))
        asked = ~np.isnan(rule.last_open)
        np.testing.assert_allclose(rule.last_open[asked], p_all[asked], rtol=1e-5)


class _Corridor(_View):
    """A view whose only free cells are row 50: path metres are |dx| x 5 cm."""

    resolution = 0.05

    def __init__(self) -> None:
        super().__init__()
        self.cost = np.full(self.known.shape, np.inf)
        self.cost[50, :] = 1.0


def _corridor_phi(xs, robot_x: int = 60) -> np.ndarray:
    phi = np.zeros((len(xs), len(FEATURES)))
    phi[:, FEATURES.index("path_m")] = [abs(x - robot_x) * 0.05 for x in xs]
    return phi


def test_the_tour_visits_the_lone_frontier_before_the_row_it_would_come_back_from():
    # Robot at x = 60: one frontier 2 m to the left, four 1-3.25 m to the
    # right. Nearest (and info-gain at equal gains) go right and come back;
    # the open tour goes left first: 2 + 5.25 m against 3.25 + 5.25 m.
    xs = [20, 80, 95, 110, 125]
    view, phi, goals = _Corridor(), _corridor_phi(xs), [(50, x) for x in xs]
    assert int(np.argmax(RegionRule(_net_saying(8.0), 0.2, 0.5)(phi, view, goals))) == 1
    tour = RegionRule(_net_saying(8.0), 0.2, 0.5, tour=8)
    score = tour(phi, view, goals)
    np.testing.assert_array_equal(np.argsort(-score), [0, 1, 2, 3, 4])
    # driving to the nearest already, it keeps that goal while the tour from
    # it (3.25 + 5.25 m) is within keep_m of the best (7.25 m), not beyond
    phi[1, FEATURES.index("current_goal")] = 1.0
    assert int(np.argmax(RegionRule(_net_saying(8.0), 0.2, 0.5, 8, 1.5)(phi, view, goals))) == 1
    assert int(np.argmax(RegionRule(_net_saying(8.0), 0.2, 0.5, 8, 1.0)(phi, view, goals))) == 0
    assert int(np.argmax(RegionRule(_net_saying(8.0), 0.2, 0.5, 8, 0.0)(phi, view, goals))) == 0
    phi[1, FEATURES.index("current_goal")] = 0.0
    # the dead ends are left out of the tour and come last, nearest first
    dead = RegionRule(_net_saying(-8.0), 0.2, 0.5, tour=8)
    np.testing.assert_array_equal(np.argsort(-dead(phi, view, goals)), [1, 2, 0, 3, 4])


def test_the_tour_asks_the_nearest_until_it_has_its_nodes_and_picks_what_asking_all_would():
    from curiosity_mapper.actors.explorer.region import map_codes

    view = _Corridor()
    codes = map_codes(view.known, view.walls)
    xs = [22, 30, 41, 55, 68, 77, 90, 101, 115, 127]
    goals, phi = [(50, x) for x in xs], _corridor_phi(xs)
    for seed in range(6):
        torch.manual_seed(seed)
        net = RegionNet(hidden=8).eval()
        with torch.no_grad():
            net.head[-1].bias.fill_(float(seed) - 3.0)
        p_all = net.p_open(codes, goals, phi)
        lazy = RegionRule(net, 0.2, 0.5, tour=2)
        full = RegionRule(_Fixed(p_all, goals), 0.2, 0.5, tour=2)
        assert int(np.argmax(lazy(phi, view, goals))) == int(np.argmax(full(phi, view, goals)))
        asked = ~np.isnan(lazy.last_open)
        np.testing.assert_allclose(lazy.last_open[asked], p_all[asked], rtol=1e-5)


def test_the_model_is_asked_a_doubling_batch_at_a_time_until_the_tour_has_its_nodes():
    view = _Corridor()
    xs = list(range(61, 161))[:40]  # 40 candidates, nearest first: x = 61, 62, ...
    goals, phi = [(50, x) for x in xs], _corridor_phi(xs)

    class Counting(_Fixed):
        def p_open(self, codes, goals, phi):
            self.batches.append(len(goals))
            return super().p_open(codes, goals, phi)

    for open_from, batches in ((0, [16]), (20, [16, 16]), (30, [16, 16, 8]), (40, [16, 16, 8])):
        p = np.array([1.0 if i >= open_from else 0.0 for i in range(len(xs))])
        judge = Counting(p, goals)
        judge.batches = []
        RegionRule(judge, 0.2, 0.5, tour=8)(phi, view, goals)
        assert judge.batches == batches, (open_from, judge.batches)


class _Fixed:
    """A judge that answers from a table of P(open) per goal cell."""

    def __init__(self, p, goals) -> None:
        self.p = dict(zip(goals, np.asarray(p), strict=True))

    def p_open(self, codes, goals, phi):
        return np.array([self.p[g] for g in goals])


def test_a_format_2_file_is_refused_and_the_model_does_not_see_the_current_goal(tmp_path):
    torch.manual_seed(0)
    net = RegionNet(hidden=8).eval()
    blob = {
        "format": "curiosity-mapper-explorer/2",
        "region": net.state_dict(),
        "meta": {"kind": "explorer", "features": list(FEATURES), "hidden": 8, "rule": {}},
    }
    torch.save(blob, tmp_path / "old.pt")
    with pytest.raises(PolicyFileError, match="train it again"):
        load_explorer(tmp_path / "old.pt")
    with pytest.raises(ValueError, match="tour"):
        RegionRule(net, 0.2, 0.5, tour=-1)
    with pytest.raises(ValueError, match="keep_m"):
        RegionRule(net, 0.2, 0.5, tour=8, keep_m=-1.0)
    # the same candidate, flagged as the goal being driven to or not: one answer
    codes = map_codes(_View().known, _View().walls)
    phi = _phi(5, n=2)
    phi[1] = phi[0]
    phi[:, FEATURES.index("current_goal")] = [0.0, 1.0]
    p = net.p_open(codes, [(50, 60), (50, 60)], phi)
    assert p[0] == p[1]
    assert "seen" not in net.state_dict()  # not in the file: the code decides
