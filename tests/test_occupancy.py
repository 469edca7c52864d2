import numpy as np
import pytest

from curiosity_mapper.common.catalog import resolve_world
from curiosity_mapper.common.occupancy import OccupancyGrid, integrate_scan_reference
from curiosity_mapper.common.raycast import beam_offsets
from curiosity_mapper.common.sim import SimConfig, Simulator
from curiosity_mapper.common.world import FREE, OCCUPIED, load_world
from tests.conftest import box_world


def drive(world, steps, seed=0):
    sim = Simulator(world, SimConfig())
    rng = np.random.default_rng(seed)
    sim.reset(world.starts[0], rng)
    for _ in range(steps):
        sim.step(np.array([rng.uniform(0.3, 1.0), rng.uniform(-1, 1)]))
        if sim.ranges.min() <= 0.2:
            sim.reset(world.starts[0], rng)
        yield sim


def test_numba_kernel_matches_the_plain_python_twin():
    world = resolve_world("env1")
    fast, slow = OccupancyGrid.for_world(world), OccupancyGrid.for_world(world)
    for sim in drive(world, 40):
        fast.integrate(sim.pose, sim.ranges, sim.offsets, 10.0, 10.0)
        integrate_scan_reference(slow, sim.pose, sim.ranges, sim.offsets, 10.0, 10.0)
    assert np.array_equal(fast.hits, slow.hits) and np.array_equal(fast.visits, slow.visits)
    np.testing.assert_allclose(fast.sum_x, slow.sum_x)
    np.testing.assert_allclose(fast.stats, slow.stats)


def test_incremental_stats_equal_a_recount():
    world = resolve_world("env3")
    grid = OccupancyGrid.for_world(world)
    for sim in drive(world, 200, seed=2):
        grid.integrate(sim.pose, sim.ranges, sim.offsets, 10.0, 10.0)
    incremental = grid.stats.copy()
    grid.recompute_stats()
    np.testing.assert_allclose(incremental, grid.stats, rtol=1e-9)


def test_a_single_scan_in_a_box_marks_walls_and_free_space():
    world = box_world(60, 60, 0.05, wall=2)
    grid = OccupancyGrid.for_world(world)
    offsets = beam_offsets(360)
    ranges = np.full(360, 1.4)  # the true distance straight to each side
    grid.integrate(np.array([1.5, 1.5, 0.0]), ranges[:1], offsets[:1], 10.0, 10.0)
    ix, iy = world.cell_of(1.5 + 1.4, 1.5)
    assert grid.hits[iy, ix] == 1 and grid.visits[iy, ix] == 1
    assert grid.occupied()[iy, ix]
    assert (grid.visits[iy, world.cell_of(1.5, 1.5)[0] : ix] == 1).all()
    assert grid.hits[iy, :ix].sum() == 0


def test_no_return_marks_free_up_to_the_usable_range_without_a_hit():
    world = box_world(400, 20, 0.05)
    grid = OccupancyGrid.for_world(world)
    grid.integrate(np.array([1.0, 0.5, 0.0]), np.array([10.0]), np.array([0.0]), 10.0, 10.0)
    assert grid.hits.sum() == 0
    assert grid.known_cells == 200  # 10 m of 0.05 m cells


def test_completeness_and_entropy_definitions():
    world = box_world(40, 40, 0.05, wall=2)
    grid = OccupancyGrid.for_world(world)
    assert grid.completeness() == 0.0
    assert grid.entropy == world.cells.size  # every unknown cell holds one bit
    sim = Simulator(world, SimConfig())
    sim.reset(world.starts[0], np.random.default_rng(0))
    for _ in range(10):
        sim.step_velocity(0.0, 1.0)
        grid.integrate(sim.pose, sim.ranges, sim.offsets, 10.0, 10.0)
    # the whole small room seen from its middle
    assert grid.completeness() > 0.97
    assert grid.entropy < 0.2 * world.cells.size
    fp = world.footprint()
    assert grid.completeness() == pytest.approx((grid.known() & fp).sum() / fp.sum())


def test_map_export_is_a_loadable_map_server_file(tmp_path):
    world = resolve_world("env1")
    grid = OccupancyGrid.for_world(world)
    for sim in drive(world, 30):
        grid.integrate(sim.pose, sim.ranges, sim.offsets, 10.0, 10.0)
    path = grid.save(tmp_path / "map.yaml")
    text = path.read_text()
    assert "image: map.pgm" in text
    cells = grid.cells()
    assert (cells == OCCUPIED).any() and (cells == FREE).any()
    # load back (a start is derived; the map has free cells)
    back = load_world(path)
    assert np.array_equal(back.cells, cells)


def test_reset_gives_a_fresh_map():
    world = resolve_world("env1")
    grid = OccupancyGrid.for_world(world)
    for sim in drive(world, 5):
        grid.integrate(sim.pose, sim.ranges, sim.offsets, 10.0, 10.0)
    grid.reset()
    assert grid.known_cells == 0 and grid.visits.sum() == 0 and grid.completeness() == 0.0


def test_a_grid_and_a_world_are_laid_cell_on_cell_whatever_their_origins():
    from curiosity_mapper.common.errors import ConfigError
    from curiosity_mapper.common.occupancy import aligned_masks, cell_overlap
    from curiosity_mapper.common.world import World

    world = World("box", np.full((30, 40), FREE, np.int8), 0.05, (1.0, 2.0), [(1.5, 2.5, 0.0)])
    margin = OccupancyGrid((50, 70), 0.05, (0.5, 1.5))  # 10 cells of margin each side
    assert cell_overlap(world, margin) == (
        (slice(0, 30), slice(0, 40)),
        (slice(10, 40), slice(10, 50)),
    )
    inner = OccupancyGrid((10, 10), 0.05, (1.5, 2.25))  # inside the world: 5 rows, 10 columns in
    assert cell_overlap(world, inner) == (
        (slice(5, 15), slice(10, 20)),
        (slice(0, 10), slice(0, 10)),
    )
    inner.visits[2, 3] = 1
    known, occupied = aligned_masks(world, inner)
    assert known.shape == world.shape and known[7, 13] and known.sum() == 1 and not occupied.any()
    far = OccupancyGrid((10, 10), 0.05, (20.0, 20.0))  # nowhere near: empty slices, no error
    on_world, on_grid = cell_overlap(world, far)
    assert world.solid[on_world].size == 0 and far.hits[on_grid].size == 0
    assert not aligned_masks(world, far)[0].any()
    with pytest.raises(ConfigError, match="resolution"):
        cell_overlap(world, OccupancyGrid((10, 10), 0.1, (1.0, 2.0)))
