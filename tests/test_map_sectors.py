"""Frontier sectors and the frontier field: the numba kernels against their
plain twins on real episodes, the geometry on hand-made maps, and the
observation a policy file carries."""

import numpy as np
import pytest

from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig, config_for_spec
from curiosity_mapper.actors.frontier_field import (
    FrontierDistance,
    field_and_cost_reference,
    frontier_field,
    frontier_field_reference,
    wall_factors,
)
from curiosity_mapper.actors.map_sectors import (
    block_masks,
    block_masks_reference,
    clear_blocks_reference,
    frontier_sectors,
    frontier_sectors_reference,
    passable_blocks,
)
from curiosity_mapper.common.errors import ConfigError, SpecMismatch
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.common.policy import Actor, load_policy, policy_meta, save_policy
from curiosity_mapper.common.spec import EnvironmentSpec
from tests.grids import RES, grid_from


def room(h: int, w: int) -> np.ndarray:
    cells = np.full((h, w), ".", dtype="<U1")
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = "#"
    return cells


def checkpoints(seed: int, **observation):
    """(env, last observation) every 10 random actions of one training-flat
    episode, and at its end; at least two."""
    env = ApartmentExploreEnv(EnvConfig(world="flat:train", start="random", **observation))
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    checked = 0
    for step in range(120):
        obs, _, term, trunc, _ = env.step(np.array([rng.uniform(0.2, 1.0), rng.uniform(-1, 1)]))
        if step % 10 == 0 or term or trunc:
            yield env, obs
            checked += 1
        if term or trunc:
            break
    assert checked >= 2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_kernel_equals_its_twin_along_real_episodes(seed):
    for env, obs in checkpoints(seed, frontier_sectors=8):
        grid, pose = env.frontiers.grid, env._estimate.pose
        seen = obs[env.environment_spec.slices()["frontier_sectors"]]
        assert np.array_equal(seen, frontier_sectors(grid, pose, 8, 10.0))  # the env's own
        for n in (4, 8, 12):
            fast = frontier_sectors(grid, pose, n, 10.0)
            assert np.array_equal(fast, frontier_sectors_reference(grid, pose, n, 10.0))


def test_an_opening_is_seen_in_the_sector_it_lies_in_relative_to_the_heading():
    cells = room(80, 80)  # 4 m x 4 m, walls all round
    cells[40:48, -1] = " "  # a 0.4 m gap in the east wall: unknown beyond
    cells = np.concatenate([cells, np.full((80, 20), " ")], axis=1)
    grid = grid_from(cells)
    pose = np.array([1.0, 2.2, 0.0])  # west of centre, facing east
    east = frontier_sectors(grid, pose, 8, 10.0)
    assert east[0] < 1.0 and np.all(east[1:] == 1.0)  # straight ahead, nowhere else
    # The gap is ~3 m away along free space (0.2 m search cells).
    assert 2.6 <= east[0] * 10.0 <= 3.4
    north = frontier_sectors(grid, np.array([1.0, 2.2, np.pi / 2]), 8, 10.0)
    assert north[6] == east[0] and np.all(np.delete(north, 6) == 1.0)  # now on the right
    assert np.array_equal(
        north, frontier_sectors_reference(grid, pose + [0, 0, np.pi / 2], 8, 10.0)
    )


def test_a_frontier_behind_a_wall_is_as_far_as_the_way_round():
    cells = room(60, 120)
    cells[:, 60] = "#"  # a wall across the room ...
    cells[50:58, 60] = "."  # ... with a door at its north end
    cells[10:30, -1] = " "  # an opening beyond the wall, to the south-east
    cells = np.concatenate([cells, np.full((60, 20), " ")], axis=1)
    grid = grid_from(cells)
    pose = np.array([2.5, 0.5, 0.0])
    (ahead,) = frontier_sectors(grid, pose, 1, 20.0) * 20.0
    cells[:, 60] = "."  # no wall at all
    (straight,) = frontier_sectors(grid_from(cells), pose, 1, 20.0) * 20.0
    assert 3.0 <= straight <= 3.7 and ahead > straight + 1.5  # round by the door
    cells[:, 60] = "#"
    cells[50:58, 60] = "#"  # close the door: nothing reachable
    assert frontier_sectors(grid_from(cells), pose, 4, 20.0).tolist() == [1.0] * 4


def test_small_groups_do_not_count_and_a_cap_bounds_the_values():
    cells = room(80, 80)
    cells[30, 30] = " "  # one unseen speck inside the room
    grid = grid_from(cells)
    assert frontier_sectors(grid, np.array([2.0, 2.0, 0.0]), 8, 10.0).tolist() == [1.0] * 8
    cells[20:60, -1] = " "  # a 2 m opening 1.9 m away, the cap at 1 m
    cells = np.concatenate([cells, np.full((80, 20), " ")], axis=1)
    values = frontier_sectors(grid_from(cells), np.array([2.0, 2.0, 0.0]), 8, 1.0)
    assert values.tolist() == [1.0] * 8 and values.dtype == np.float32


def test_the_observation_carries_the_sectors_and_a_policy_file_brings_them_back(tmp_path):
    env = ApartmentExploreEnv(EnvConfig(frontier_sectors=6))
    spec = env.environment_spec
    assert spec == EnvironmentSpec(80, frontier_sectors=6) and spec.obs_dim == 93
    obs, _ = env.reset(seed=0)
    at = spec.slices()
    assert [s["name"] for s in spec.layout()][-2:] == ["actions_left_fraction", "frontier_sectors"]
    assert obs.shape == env.observation_space.shape == (93,)
    assert np.all((obs[at["frontier_sectors"]] > 0) & (obs[at["frontier_sectors"]] <= 1))
    assert obs[at["frontier_sectors"]].min() < 1.0  # a fresh map has frontiers all round
    assert EnvironmentSpec.from_dict(spec.to_dict()) == spec
    path = save_policy(tmp_path / "p.pt", Actor(93, 8, 2, spec.scale()), policy_meta(spec, 8, 2))
    _, meta = load_policy(path)
    back = config_for_spec(EnvConfig(), EnvironmentSpec.from_meta(meta))
    assert back.frontier_sectors == 6
    # Every observation a reset gives starts from an empty map of the new flat.
    first = obs[at["frontier_sectors"]].copy()
    for _ in range(30):
        env.step(np.array([0.5, 0.3]))
    again, _ = env.reset(seed=0)
    assert np.array_equal(again[at["frontier_sectors"]], first)


def field_of(grid: OccupancyGrid, pose: np.ndarray, g: int, twin: bool = False) -> np.ndarray:
    free, frontier, solid = block_masks_reference(grid, 0.25, 0.5, 4)
    fn = frontier_field_reference if twin else frontier_field
    return fn(free, frontier, solid, pose, g, RES * 4, grid.origin)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_field_kernel_equals_its_twin_along_real_episodes(seed):
    # The explored stop keeps the path cost; 500 actions never pass in this episode.
    for env, obs in checkpoints(seed, frontier_field=8, explored_stop=500):
        grid, pose = env.frontiers.grid, env._estimate.pose
        for g in (4, 8, 16):
            fast = field_of(grid, pose, g)
            assert np.array_equal(fast, field_of(grid, pose, g, twin=True))
        # The env's own masks (numba) give what the plain masks give.
        assert np.array_equal(obs[env.environment_spec.slices()["frontier_field"]], fast[::2])
        cost = cost_of(grid, pose)
        assert cost == cost_of(grid, pose, twin=True) and env.frontiers.cost == cost
        assert 0.0 <= cost < np.inf  # a map being explored has a frontier in reach


def cost_of(grid: OccupancyGrid, pose: np.ndarray, twin: bool = False) -> float:
    free, frontier, solid = block_masks_reference(grid, 0.25, 0.5, 4)
    if twin:
        return field_and_cost_reference(free, frontier, solid, pose, 0, RES * 4, grid.origin)[1]
    return FrontierDistance(free, frontier, solid, RES * 4, grid.origin).cost(pose)


def test_the_field_points_round_a_wall_through_the_door_not_at_the_frontier():
    cells = room(60, 120)
    cells[:, 60] = "#"  # a wall across the room ...
    cells[44:56, 60] = "."  # ... with a 0.6 m door at its north end
    cells[10:30, -1] = " "  # an opening beyond the wall, to the south-east
    cells = np.concatenate([cells, np.full((60, 20), " ")], axis=1)
    grid = grid_from(cells)
    pose = np.array([2.5, 0.8, 0.0])  # south of the door's line, facing the wall
    values = field_of(grid, pose, 8)
    # The frontier's bearing is east (straight ahead), behind the wall; the
    # way to it starts north (left: direction 2 of 8), towards the door.
    assert np.argmin(values) in (1, 2) and values.min() < -0.5
    assert values[0] > values[2] and values[6] > 0  # not into the wall, not away south
    assert np.array_equal(values, field_of(grid, pose, 8, twin=True))
    # Past the door, downhill turns south-east, towards the opening.
    east = field_of(grid, np.array([4.0, 2.5, 0.0]), 8)
    assert np.argmin(east) in (6, 7, 0) and east.min() < -0.5


def test_the_path_cost_goes_round_the_wall_and_falls_on_the_way_through_the_door():
    cells = room(60, 120)
    cells[:, 60] = "#"
    cells[44:56, 60] = "."  # the 0.6 m door at the north end of the wall
    cells[10:30, -1] = " "  # the frontier: an opening beyond the wall, south-east
    cells = np.concatenate([cells, np.full((60, 20), " ")], axis=1)
    grid = grid_from(cells)
    far = cost_of(grid, np.array([2.5, 0.8, 0.0]))
    # The straight line to the opening is 3.5 m, the way through the door
    # about 4.9 m (plus the blocks along walls, at 3 times their length).
    assert 4.9 < far < 7.0
    at_door = cost_of(grid, np.array([3.1, 2.5, 0.0]))
    beyond = cost_of(grid, np.array([4.5, 1.5, 0.0]))
    assert far > at_door > beyond > 0.0
    assert far == cost_of(grid, np.array([2.5, 0.8, 0.0]), twin=True)
    cells[10:30, 119] = "#"  # close the opening, drop what lies beyond: no frontier
    assert cost_of(grid_from(cells[:, :120]), np.array([2.5, 0.8, 0.0])) == np.inf


def test_the_cheap_way_keeps_off_walls_and_a_closed_map_is_uphill_everywhere():
    cells = room(80, 80)
    cells[60:76, -1] = " "  # an opening in the east wall near the north corner
    cells = np.concatenate([cells, np.full((80, 20), " ")], axis=1)
    grid = grid_from(cells)
    # Hugging the north wall, facing east: the path along the wall costs more
    # than one a block further in, so south-east is steeper than east.
    hug = field_of(grid, np.array([2.0, 3.7, 0.0]), 8)
    assert hug[7] < hug[0] < 1.0
    cells[60:76, 80] = "#"
    closed = field_of(grid_from(cells[:, :81]), np.array([2.0, 2.0, 0.0]), 8)
    assert closed.tolist() == [1.0] * 8  # no frontier left: nothing downhill


def test_only_the_blocks_touching_a_wall_cost_more():
    cells = room(80, 80)
    cells[60:76, -1] = " "  # the opening in the east wall near the north corner
    cells = np.concatenate([cells, np.full((80, 20), " ")], axis=1)
    grid = grid_from(cells)
    free, _, solid = block_masks_reference(grid, 0.25, 0.5, 4)
    # Block rows 18, 17, 16, 15 lie 1, 2, 3, 4 blocks below the north wall (row 19).
    assert wall_factors(free, solid, 3.0)[15:19, 5].tolist() == [1.0, 1.0, 1.0, 3.0]


def test_a_policy_file_with_a_wider_field_margin_is_refused_with_the_reason(tmp_path):
    spec = ApartmentExploreEnv(EnvConfig(frontier_field=8)).environment_spec
    assert spec.frontier_field_margin == 1 and spec.to_dict()["frontier_field_margin"] == 1
    path = save_policy(tmp_path / "p.pt", Actor(95, 8, 2, spec.scale()), policy_meta(spec, 8, 2))
    _, meta = load_policy(path)  # the margin key of every file written so far loads
    assert EnvironmentSpec.from_meta(meta) == spec
    # A file written before the margin existed reads as margin 1.
    old = {k: v for k, v in spec.to_dict().items() if k != "frontier_field_margin"}
    assert EnvironmentSpec.from_dict(old) == spec
    with pytest.raises(SpecMismatch, match="2-block wall margin.*no longer"):
        EnvironmentSpec.from_dict({**spec.to_dict(), "frontier_field_margin": 2})


def test_the_field_is_laid_out_last_and_a_policy_file_brings_it_back(tmp_path):
    env = ApartmentExploreEnv(EnvConfig(frontier_sectors=4, frontier_field=8))
    spec = env.environment_spec
    assert spec == EnvironmentSpec(80, 0, 10.0, 4, 8) and spec.obs_dim == 99
    assert [s["name"] for s in spec.layout()][-2:] == ["frontier_sectors", "frontier_field"]
    obs, _ = env.reset(seed=0)
    field = obs[spec.slices()["frontier_field"]]
    assert env.observation_space.contains(obs) and field.min() < 0  # a way out downhill
    path = save_policy(tmp_path / "p.pt", Actor(99, 8, 2, spec.scale()), policy_meta(spec, 8, 2))
    _, meta = load_policy(path)
    assert meta["frontier_field"] == 8
    assert config_for_spec(EnvConfig(), EnvironmentSpec.from_meta(meta)).frontier_field == 8
    with pytest.raises(SpecMismatch, match="field directions"):
        spec.check(EnvironmentSpec(80, 0, 10.0, 4), "the policy", "the env")


@pytest.mark.parametrize("seed", [0, 1])
def test_the_clearance_kernel_equals_its_twin_along_real_episodes(seed):
    closed = 0
    for env, obs in checkpoints(seed, frontier_sectors=8, frontier_clearance=0.25):
        grid, pose = env.frontiers.grid, env._estimate.pose
        free, _, _ = block_masks(grid)
        for clearance in (0.15, 0.25, 0.4):
            fast = passable_blocks(grid, free, clearance)
            assert np.array_equal(fast, clear_blocks_reference(free, grid, 0.25, 4, clearance))
            assert not (fast & ~free).any()  # only free blocks can be passable
        closed += int((free & ~passable_blocks(grid, free, 0.25)).sum())
        seen = obs[env.environment_spec.slices()["frontier_sectors"]]
        fast = frontier_sectors(grid, pose, 8, 10.0, clearance=0.25)
        assert np.array_equal(seen, fast)  # the env searches the passable blocks
        assert np.array_equal(fast, frontier_sectors_reference(grid, pose, 8, 10.0, clearance=0.25))
    assert closed > 0  # the walls of a real flat close some blocks


def gap_room(gap_cells: int) -> np.ndarray:
    """A 3 x 6 m room cut by a wall at x = 3 m with a ``gap_cells`` gap in its
    middle, and an opening in the east wall beyond it (the frontier)."""
    cells = room(60, 120)
    cells[:, 60] = "#"
    lo = 30 - gap_cells // 2
    cells[lo : lo + gap_cells, 60] = "."
    cells[20:40, -1] = " "
    return np.concatenate([cells, np.full((60, 20), " ")], axis=1)


def clear_cost(cells: np.ndarray, pose, clearance: float) -> float:
    grid = grid_from(cells)
    free, frontier, solid = block_masks(grid)
    reach = passable_blocks(grid, free, clearance)
    return FrontierDistance(reach, frontier, solid, RES * 4, grid.origin).cost(np.asarray(pose))


def test_a_clearance_closes_a_gap_the_robot_cannot_pass_and_keeps_a_door_open():
    west = [1.5, 1.5, 0.0]  # west of the wall; the frontier lies east of it
    narrow, door = gap_room(8), gap_room(16)  # a 0.4 m gap, a 0.8 m door
    # Without a clearance the 0.4 m gap is a way (the robot's disk is 0.3 m
    # and the crash line 0.25 m from its centre); with 0.25 m it is closed.
    assert clear_cost(narrow, west, 0.0) < np.inf
    assert clear_cost(narrow, west, 0.25) == np.inf
    # The door stays open, and the way through it costs about as much.
    off, on = clear_cost(door, west, 0.0), clear_cost(door, west, 0.25)
    assert on < np.inf and abs(on - off) < 1.0
    # A robot standing 0.26 m from a wall (its block closed) still reads a cost.
    assert clear_cost(door, [1.5, 0.31, 0.0], 0.25) < np.inf
    # The sectors search the same blocks: nothing is reachable through the gap.
    grid = grid_from(narrow)
    assert frontier_sectors(grid, np.array(west), 8, 10.0, clearance=0.25).tolist() == [1.0] * 8
    assert frontier_sectors(grid, np.array(west), 8, 10.0).min() < 1.0


def test_the_clearance_travels_in_the_spec_and_a_policy_file(tmp_path):
    env = ApartmentExploreEnv(EnvConfig(frontier_field=8, frontier_clearance=0.25))
    spec = env.environment_spec
    assert spec.frontier_clearance == 0.25 and spec.obs_dim == 95  # the layout is the same
    assert env.frontiers.clearance == 0.25
    path = save_policy(tmp_path / "p.pt", Actor(95, 8, 2, spec.scale()), policy_meta(spec, 8, 2))
    _, meta = load_policy(path)
    cfg = config_for_spec(EnvConfig(), EnvironmentSpec.from_meta(meta))
    assert cfg.frontier_clearance == 0.25
    with pytest.raises(SpecMismatch, match="0.25 m off walls"):
        EnvironmentSpec(80, frontier_field=8).check(spec, "the policy", "the env")
    # A file written before the clearance existed reads as none.
    old = {k: v for k, v in spec.to_dict().items() if k != "frontier_clearance"}
    assert EnvironmentSpec.from_dict(old).frontier_clearance == 0.0
    with pytest.raises(ConfigError, match="clearance"):
        ApartmentExploreEnv(EnvConfig(frontier_field=8, frontier_clearance=-0.1))
    with pytest.raises(SpecMismatch):
        EnvironmentSpec(80, frontier_clearance=-0.1)
