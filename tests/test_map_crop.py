"""The egocentric map crop: the kernel against its twin, the frame it is drawn
in, and the crop travelling in the spec, the observation and a policy file."""

from __future__ import annotations

import math

import numpy as np
import pytest

from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig, config_for_spec
from curiosity_mapper.actors.map_crop import (
    FREE,
    SOLID,
    UNKNOWN,
    MapCrop,
    egocentric_crop_reference,
    samples_per_side,
)
from curiosity_mapper.actors.map_sectors import FREE_THRESHOLD
from curiosity_mapper.common.errors import ConfigError, SpecMismatch
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.common.policy import Actor, load_policy, policy_meta, save_policy
from curiosity_mapper.common.spec import EnvironmentSpec
from tests.grids import RES, grid_from


def crop(grid: OccupancyGrid, pose, n: int, cell: float) -> np.ndarray:
    return MapCrop(n, cell, FREE_THRESHOLD)(grid, np.asarray(pose, float)).reshape(n, n).copy()


@pytest.mark.parametrize("seed", [0, 1])
def test_the_kernel_equals_its_twin_along_real_episodes(seed):
    env = ApartmentExploreEnv(EnvConfig(world="flat:train", start="random", map_crop=9))
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    at = env.environment_spec.slices()["map_crop"]
    checked = 0
    for step in range(60):
        if step % 3 == 0:
            grid, pose = env.frontiers.grid, env._estimate.pose
            twin = egocentric_crop_reference(grid, FREE_THRESHOLD, pose, 9, 0.1)
            assert np.array_equal(obs[at].reshape(9, 9), twin)  # what the env observed
            for n, cell in ((5, 0.05), (8, 0.15), (11, 0.2)):  # 1, 3 and 4 samples a side
                fast = crop(grid, pose, n, cell)
                assert np.array_equal(fast, egocentric_crop_reference(grid, 0.25, pose, n, cell))
            checked += 1
        obs, _, term, trunc, _ = env.step(np.array([rng.uniform(0.2, 1.0), rng.uniform(-1, 1)]))
        if term or trunc:
            break
    assert checked >= 2
    # Around the start the robot has seen walls and free floor, and not all of it.
    values = set(np.unique(obs[at]).tolist())
    assert values <= {SOLID, FREE, UNKNOWN} and {SOLID, FREE} <= values


def test_the_crop_is_drawn_in_the_robots_frame_and_turns_with_it():
    # A 2 m room; the east wall (x = 1.95-2.0 m) is 0.35 m ahead of a robot at
    # x = 1.6 m facing east. The crop's rows run along the heading, its
    # columns to the left.
    cells = np.full((40, 40), ".", dtype="<U1")
    cells[:, -1] = "#"
    cells[:, :5] = " "  # the west strip is unseen
    grid = grid_from(cells)
    east = crop(grid, (1.6, 1.0, 0.0), 9, 0.1)  # squares 0.1 m, rows -0.4 .. +0.4 m ahead
    assert (east[-1] == SOLID).all()  # the row 0.35-0.45 m ahead holds the wall
    assert (east[:-1] == FREE).all()
    # Facing north, the same wall is on the robot's right: the first column.
    north = crop(grid, (1.6, 1.0, math.pi / 2), 9, 0.1)
    assert np.array_equal(north, np.rot90(east, k=-1))
    # Facing west at the unseen strip (0.05-0.25 m), far from the wall: unknown ahead.
    west = crop(grid, (0.55, 1.0, math.pi), 9, 0.1)
    assert (west[-1] == UNKNOWN).all() and (west[0] == FREE).all()
    # Off the map is unknown, not free.
    assert (crop(grid, (0.0, -5.0, 0.0), 3, 0.1) == UNKNOWN).all()


def test_a_wall_one_cell_thick_cannot_fall_between_two_samples():
    cells = np.full((40, 40), ".", dtype="<U1")
    cells[:, 24] = "#"  # x = 1.20-1.25 m
    grid = grid_from(cells)
    assert samples_per_side(0.2, RES) == 4 and samples_per_side(0.05, RES) == 1
    for x in np.arange(0.3, 0.7, 0.013):  # wherever the squares' edges fall
        seen = crop(grid, (x, 1.0, 0.0), 11, 0.2)
        rows = np.flatnonzero((seen == SOLID).any(axis=1))  # outer columns lie off the map
        ahead = (rows - 5) * 0.2  # the row's centre, metres ahead
        assert len(rows) == 1 and abs(x + ahead[0] - 1.225) <= 0.1 + 1e-9, (x, rows)


def test_the_crop_travels_in_the_spec_the_observation_and_a_policy_file(tmp_path):
    env = ApartmentExploreEnv(EnvConfig(frontier_field=8, map_crop=7, map_crop_cell=0.15))
    spec = env.environment_spec
    assert spec.map_crop == 7 and spec.map_crop_cell == 0.15 and spec.obs_dim == 95 + 49
    assert spec.layout()[-1] == {"name": "map_crop", "start": 95, "size": 49}
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    path = save_policy(tmp_path / "p.pt", Actor(144, 8, 2, spec.scale()), policy_meta(spec, 8, 2))
    _, meta = load_policy(path)
    back = config_for_spec(EnvConfig(), EnvironmentSpec.from_meta(meta))
    assert (back.map_crop, back.map_crop_cell) == (7, 0.15)
    with pytest.raises(SpecMismatch, match="7 x 7 map crop of 0.15 m squares"):
        EnvironmentSpec(80, frontier_field=8).check(spec, "the policy", "the env")
    with pytest.raises(SpecMismatch, match="map crop"):
        EnvironmentSpec(80, frontier_field=8, map_crop=7).check(spec, "the policy", "the env")
    # Files written before the crop existed read as no crop; no crop, no entries.
    old = {k: v for k, v in spec.to_dict().items() if not k.startswith("map_crop")}
    assert EnvironmentSpec.from_dict(old) == EnvironmentSpec(80, frontier_field=8)
    assert "map crop" not in EnvironmentSpec(80).describe()
    for bad in ({"map_crop": -1}, {"map_crop": 3, "map_crop_cell": 0.0}):
        with pytest.raises(ConfigError, match="--map-crop"):
            ApartmentExploreEnv(EnvConfig(**bad))
        with pytest.raises(SpecMismatch):
            EnvironmentSpec(80, **bad)


def test_the_crop_alone_keeps_its_own_map():
    env = ApartmentExploreEnv(EnvConfig(map_crop=21, map_crop_cell=0.2))  # 4.2 m a side
    assert env.environment_spec.obs_dim == 87 + 441 and env.frontiers.n == 0
    obs, _ = env.reset(seed=0)
    first = obs[-441:].copy()
    assert (first == FREE).any() and (first == SOLID).any()
    for _ in range(3):
        obs, *_ = env.step(np.array([0.0, 1.0]))  # turning on the spot turns the crop
    assert not np.array_equal(obs[-441:], first)
