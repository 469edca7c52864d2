import numpy as np
import pytest

from curiosity_mapper.common.catalog import resolve_world
from curiosity_mapper.common.robot import LidarConfig, OdometryConfig, RobotConfig, disk_collides
from curiosity_mapper.common.sim import SimConfig, Simulator
from tests.conftest import box_world


def quiet_cfg(**robot):
    return SimConfig(
        robot=RobotConfig(**robot),
        lidar=LidarConfig(noise_std=0.0),
        odometry=OdometryConfig(srr=0.0, srt=0.0, str=0.0, stt=0.0),
    )


def test_straight_and_arc_motion_are_exact():
    world = box_world(200, 200)
    sim = Simulator(world, quiet_cfg())
    sim.reset(np.array([3.0, 5.0, 0.0]), np.random.default_rng(0))
    dist, collided = sim.step(np.array([1.0, 0.0]))
    assert not collided and dist == pytest.approx(0.4 * 0.5)
    np.testing.assert_allclose(sim.pose, [3.2, 5.0, 0.0], atol=1e-12)
    # full turn rate: a quarter circle takes pi/2 s; radius v/w = 0.4 m
    sim.reset(np.array([5.0, 5.0, 0.0]), np.random.default_rng(0))
    sim.step_velocity(0.4, 1.0)
    th = 0.5
    np.testing.assert_allclose(
        sim.pose, [5 + 0.4 * np.sin(th), 5 + 0.4 * (1 - np.cos(th)), th], atol=1e-12
    )
    np.testing.assert_allclose(sim.odom, sim.pose, atol=1e-12)  # noise-free odometry is exact


def test_the_robot_never_passes_through_walls():
    world = resolve_world("env1")
    sim = Simulator(world, SimConfig())
    rng = np.random.default_rng(3)
    sim.reset(world.starts[0], rng)
    collisions = 0
    for _ in range(3000):
        _, collided = sim.step(np.array([1.0, rng.uniform(-0.3, 0.3)]))
        collisions += collided
        assert not disk_collides(
            world.solid, *world.origin, world.resolution, *sim.pose[:2], sim.cfg.robot.radius
        )
        assert world.reachable()[world.cell_of(*sim.pose[:2])[::-1]]
    assert collisions > 0  # it did push against walls


def test_scan_clipped_to_the_lidar_limits_and_noisy():
    world = box_world(40, 40)
    sim = Simulator(world, SimConfig())
    sim.reset(np.array([0.3, 1.0, 0.0]), np.random.default_rng(0))
    r = sim.ranges
    assert r.shape == (80,) and r.min() >= 0.2 and r.max() <= 10.0
    quiet = Simulator(world, quiet_cfg())
    quiet.reset(np.array([0.3, 1.0, 0.0]), np.random.default_rng(0))
    diff = r - quiet.ranges
    assert 0.003 < diff.std() < 0.03  # 0.01 m noise


def test_odometry_drifts_like_the_motion_model():
    world = box_world(400, 400)
    errors = []
    for seed in range(40):
        sim = Simulator(world, SimConfig())
        sim.reset(np.array([10.0, 10.0, 0.0]), np.random.default_rng(seed))
        for _ in range(20):
            sim.step(np.array([1.0, 0.0]))  # 4 m straight
        errors.append(sim.odom - sim.pose)
    errors = np.array(errors)
    # heading: per step srt * 0.2 m = 0.02 rad std, over 20 steps ~ 0.089 rad
    assert 0.05 < errors[:, 2].std() < 0.14
    assert np.abs(errors[:, :2]).max() > 0.01  # position drifts too


def test_same_seed_same_run():
    world = resolve_world("env2")

    def run(seed):
        sim = Simulator(world, SimConfig())
        sim.reset(world.starts[1], np.random.default_rng(seed))
        out = []
        for i in range(50):
            sim.step(np.array([0.7, np.sin(i / 5)]))
            out.append(np.concatenate([sim.pose, sim.odom, sim.ranges]))
        return np.array(out)

    assert np.array_equal(run(5), run(5))
    assert not np.array_equal(run(5), run(6))


def test_start_overlapping_a_wall_is_refused():
    world = box_world(40, 40)
    sim = Simulator(world, SimConfig())
    with pytest.raises(ValueError, match="overlaps a wall"):
        sim.reset(np.array([0.15, 1.0, 0.0]), np.random.default_rng(0))


def test_configs_refuse_nonsense():
    with pytest.raises(ValueError):
        RobotConfig(radius=0)
    with pytest.raises(ValueError):
        LidarConfig(min_range=5, max_range=1)
    with pytest.raises(ValueError):
        OdometryConfig(srr=-1)
