import math

import numpy as np
import pytest

from curiosity_mapper.bench.slam import ate, record_route, run_filter
from curiosity_mapper.common.catalog import resolve_world
from curiosity_mapper.common.occupancy import match_field
from curiosity_mapper.common.sim import SimConfig
from curiosity_mapper.slam_service.kernels import (
    hill_climb,
    hill_climb_reference,
    plan_copies,
    scan_geometry,
    score_pose,
    score_pose_reference,
    systematic_resample,
)
from curiosity_mapper.slam_service.rbpf import RBPF, RbpfConfig, map_spec_for


@pytest.fixture(scope="module")
def env1_run():
    world = resolve_world("env1")
    route = record_route(world, SimConfig(), seed=3, max_steps=120)
    estimates, times, f = run_filter(world, route, RbpfConfig(particles=30), seed=1)
    return world, route, estimates, f


def test_filter_tracks_a_known_trajectory(env1_run):
    world, route, estimates, f = env1_run
    assert len(route.truth) > 60
    slam, odom = ate(estimates, route.truth), ate(route.odom, route.truth)
    assert slam < 0.5 * odom
    assert slam < 0.15
    assert f.processed > 0.8 * (len(route.truth) - 1)  # the robot moves >= 0.05 m per action


def test_kept_match_field_equals_the_one_from_counts(env1_run):
    _, _, _, f = env1_run
    for i in (0, f.best_index()):
        ref = match_field(f.hits[i], f.visits[i], f.sum_x[i], f.sum_y[i])
        np.testing.assert_allclose(f.field[i], ref, rtol=1e-6, equal_nan=True)
        bits = np.unpackbits(f.mask[i], axis=1, bitorder="little")[:, : f.hits.shape[2]]
        assert np.array_equal(bits.astype(bool), np.isfinite(ref[..., 0]))


def test_score_kernel_matches_the_plain_python_twin(env1_run):
    world, route, _, f = env1_run
    i, spec, cfg = f.best_index(), f.spec, f.cfg
    rng = np.random.default_rng(0)
    ranges = route.ranges[-1]
    for _ in range(10):
        pose = f.poses[i] + rng.normal(0, [0.05, 0.05, 0.05])
        beams = scan_geometry(ranges, f._cos, f._sin, cfg.usable_range, spec.resolution)
        fast = score_pose(
            f.field[i],
            f.mask[i],
            *spec.origin,
            spec.resolution,
            *pose,
            beams,
            cfg.sigma,
            cfg.lsigma,
            1,
        )
        slow = score_pose_reference(
            (f.hits[i], f.visits[i], f.sum_x[i], f.sum_y[i]),
            spec.origin,
            spec.resolution,
            pose,
            ranges,
            f.offsets,
            cfg.usable_range,
            cfg.sigma,
            cfg.lsigma,
        )
        np.testing.assert_allclose(fast, slow, rtol=1e-5)


def test_a_bound_gives_up_only_poses_that_cannot_beat_it(env1_run):
    world, route, _, f = env1_run
    i, spec, cfg = f.best_index(), f.spec, f.cfg
    args = (f.field[i], f.mask[i], *spec.origin, spec.resolution)
    beams = scan_geometry(route.ranges[-1], f._cos, f._sin, cfg.usable_range, spec.resolution)
    rng = np.random.default_rng(1)
    given_up = 0
    for _ in range(40):
        pose = route.truth[-1] + rng.normal(0, [0.05, 0.05, 0.05])
        exact = score_pose(*args, *pose, beams, cfg.sigma, cfg.lsigma, 1)
        bound = exact[0] + rng.uniform(-3.0, 3.0)
        got = score_pose(*args, *pose, beams, cfg.sigma, cfg.lsigma, 1, bound)
        if exact[0] > bound:
            assert got == exact  # a pose that beats the bound is scored in full
        else:
            assert got == (-math.inf, -math.inf)
            given_up += 1
    assert 5 < given_up < 35


def test_hill_climb_matches_its_twin_and_corrects_an_offset(env1_run):
    world, route, _, f = env1_run
    i, spec, cfg = f.best_index(), f.spec, f.cfg
    ranges = route.ranges[-1]
    args = (f.field[i], f.mask[i], *spec.origin, spec.resolution)
    beams = scan_geometry(ranges, f._cos, f._sin, cfg.usable_range, spec.resolution)

    def score(p):
        return score_pose(*args, *p, beams, cfg.sigma, cfg.lsigma, 1)[0]

    # The map is in this particle's frame: the scan belongs at its own pose.
    home = f.poses[i].copy()
    start = home + np.array([0.08, -0.06, 0.04])
    out = np.zeros(3)
    s, like, start_like, evals = hill_climb(
        *args, start.copy(), beams, cfg.sigma, cfg.lsigma, 1, 0.05, 0.05, 5, out
    )
    pose_ref, s_ref, evals_ref = hill_climb_reference(score, tuple(start), 0.05, 0.05, 5)
    np.testing.assert_allclose(out, pose_ref, atol=1e-12)
    assert s == pytest.approx(s_ref)
    assert evals < evals_ref  # the climber skips the pose it just left
    assert 20 < evals < 150 and like > start_like
    err = np.hypot(*(out[:2] - home[:2]))
    assert err < 0.5 * np.hypot(0.08, 0.06)


def test_systematic_resampling():
    n = 50
    assert np.array_equal(systematic_resample(np.full(n, 1 / n), 0.5), np.arange(n))
    w = np.zeros(n)
    w[7] = 1.0
    assert (systematic_resample(w, 0.3) == 7).all()
    rng = np.random.default_rng(0)
    w = rng.random(n)
    counts = np.bincount(systematic_resample(w, rng.random()), minlength=n)
    assert counts.sum() == n
    assert np.all(np.abs(counts - n * w / w.sum()) < 1.0 + 1e-9)  # low variance


def test_resampling_copies_only_into_freed_slots():
    indices = np.array([0, 0, 0, 2, 3, 3])  # 1, 4, 5 not drawn
    order, src, dst = plan_copies(indices)
    assert sorted(order.tolist()) == sorted(indices.tolist())
    assert len(src) == 3 and set(dst.tolist()) == {1, 4, 5}
    assert all(order[k] == k for k in (0, 2, 3))  # survivors keep their slots


def test_neff_and_selective_resampling():
    world = resolve_world("env2")
    route = record_route(world, SimConfig(), seed=0, max_steps=80)
    cfg = RbpfConfig(particles=20)
    f = RBPF(cfg, map_spec_for(world), seed=0)
    f.start(route.truth[0], route.odom[0], route.ranges[0])
    assert f.neff == pytest.approx(20.0)
    resampled_seen = False
    for t in range(1, len(route.truth)):
        u = f.update(route.odom[t], route.ranges[t])
        assert 1.0 <= u.neff <= 20.0 + 1e-9
        if u.resampled:
            resampled_seen = True
            assert u.neff < 0.5 * 20
            assert (f.log_weights == 0).all()
    assert f.resamples >= 1 and resampled_seen
    # resampling duplicates maps: every slot still holds a consistent map
    for i in range(cfg.particles):
        np.testing.assert_array_equal(
            np.isfinite(f.field[i, ..., 0]),
            np.isfinite(match_field(f.hits[i], f.visits[i], f.sum_x[i], f.sum_y[i])[..., 0]),
        )


def test_small_motions_are_not_processed_but_still_move_particles():
    world = resolve_world("env1")
    f = RBPF(RbpfConfig(particles=10), map_spec_for(world), seed=0)
    route = record_route(world, SimConfig(), seed=0, max_steps=3)
    f.start(route.truth[0], route.odom[0], route.ranges[0])
    odom = route.odom[0] + np.array([0.02, 0.0, 0.0])
    u = f.update(odom, route.ranges[0])
    assert not u.processed and f.processed == 0
    assert np.ptp(f.poses[:, 0]) > 0  # motion noise was sampled
    u = f.update(odom + np.array([0.04, 0.0, 0.0]), route.ranges[0])
    assert u.processed  # 0.06 m accumulated


def test_start_again_gives_a_fresh_map():
    world = resolve_world("env1")
    route = record_route(world, SimConfig(), seed=0, max_steps=20)
    _, _, f = run_filter(world, route, RbpfConfig(particles=10), seed=0)
    many = f.stats[0, 0]
    f.start(route.truth[0], route.odom[0], route.ranges[0])
    assert f.stats[0, 0] < many
    single = RBPF(RbpfConfig(particles=10), f.spec, seed=0)
    single.start(route.truth[0], route.odom[0], route.ranges[0])
    assert f.stats[0, 0] == single.stats[0, 0]
    assert np.array_equal(f.hits, single.hits)


def test_filter_needs_no_ground_truth():
    world = resolve_world("env2")
    spec = map_spec_for(world)
    assert spec.complete_cells == world.footprint_cells()
    f = RBPF(RbpfConfig(particles=4), spec)
    assert not hasattr(f, "world")
    assert math.isclose(spec.origin[0], world.origin[0] - 1.0)


def test_config_refuses_nonsense():
    with pytest.raises(ValueError):
        RbpfConfig(particles=0)
    with pytest.raises(ValueError):
        RbpfConfig(sigma=0)


def test_best_map_exports_as_map_server_files(env1_run, tmp_path):
    from curiosity_mapper.common.world import OCCUPIED, load_world

    _, _, _, f = env1_run
    path = f.best_map().save(tmp_path / "slam_map.yaml", name="slam")
    back = load_world(path)
    assert back.resolution == f.spec.resolution
    assert back.origin == tuple(f.spec.origin)
    assert (back.cells == OCCUPIED).sum() > 100


def test_best_map_is_a_copy_of_the_best_particles_counts(env1_run):
    _, _, _, f = env1_run
    i = f.best_index()
    grid = f.best_map()
    np.testing.assert_array_equal(grid.counts, f.counts[i])
    np.testing.assert_array_equal(grid.stats, f.stats[i])
    assert grid.occupied_threshold == f.cfg.occupied_threshold
    grid.counts[:] = 0  # the planners' copy: writing to it leaves the filter's map
    assert f.counts[i].any()


def test_best_map_view_reads_the_filter_and_cannot_write_it(env1_run):
    """What the in-process pose source hands the planners: no copy, read-only."""
    _, _, _, f = env1_run
    i = f.best_index()
    view = f.best_map(copy=False)
    assert np.shares_memory(view.counts, f.counts[i])
    np.testing.assert_array_equal(view.stats, f.stats[i])
    with pytest.raises(ValueError, match="read-only"):
        view.counts[0, 0, 0] = 1
    assert f.counts.flags.writeable  # the filter's own array stays writable


def test_filter_does_not_diverge_on_a_recorded_training_episode():
    """500 actions of a curiosity agent circling in env1's bedroom (recorded
    from training). With gmapping's ogain 3 and 80 beams the weights stayed
    nearly flat, far particles survived, and with this seed the best particle
    jumped 1.7 m at action 220."""
    d = np.load("tests/data/env1_training_episode.npz")
    world = resolve_world("env1")
    f = RBPF(RbpfConfig(), map_spec_for(world), seed=4)
    f.start(d["truth"][0], d["odom"][0], d["ranges"][0].astype(float))
    worst, spread = 0.0, []
    for t in range(1, len(d["truth"])):
        u = f.update(d["odom"][t], d["ranges"][t].astype(float))
        worst = max(worst, float(np.hypot(*(u.pose[:2] - d["truth"][t][:2]))))
        spread.append(float(np.hypot(*(f.poses[:, :2] - d["truth"][t][:2]).T).max()))
    assert worst < 0.3
    assert np.median(spread) < 0.5  # no particle cloud of metres


def test_an_rbpf_episode_replays_alone_whatever_ran_before_it():
    """The in-process filter draws each episode's noise from the env's seed
    for it (as the service does on a reset), so that one run of an
    evaluation (seed + 1000 k + r) replays alone, not only after the same
    episodes; before, the filter's stream ran on across episodes."""
    from curiosity_mapper.wiring import make_env

    def episode(env, seed: int, actions: int) -> np.ndarray:
        env.reset(seed=seed, options={"start": 0})
        poses = []
        for _ in range(actions):
            *_, info = env.step(np.array([0.6, 0.4], np.float32))
            poses.append(info["pose_estimate"])
        return np.array(poses)

    alone = episode(make_env(pose_source="rbpf"), 7, 25)
    env = make_env(pose_source="rbpf")
    episode(env, 3, 11)  # another episode first, of another length
    np.testing.assert_array_equal(episode(env, 7, 25), alone)
    assert not np.array_equal(episode(env, 8, 25), alone)  # the seed still matters
