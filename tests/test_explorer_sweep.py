"""The chooser's endgame (actors/explorer/sweep.py): with no frontier left it
drives to where a scan would see the map's gaps between beams, and stops
once none is left to see."""

from __future__ import annotations

import numpy as np
import pytest

from curiosity_mapper.actors.explorer import Chooser, ChooserConfig, LinearScorer, info_gain_weights
from curiosity_mapper.actors.explorer.sweep import (
    REACHED_M,
    SWEEP_RANGE,
    SWEEP_RAYS,
    box_sums,
    gap_targets,
)
from curiosity_mapper.actors.planners.kernels import visible_unknown
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.occupancy import OccupancyGrid


def box_sums_reference(cells: np.ndarray, f: int, r: int) -> np.ndarray:
    """Plain twin of :func:`box_sums`: each block's square counted cell by cell."""
    h, w = cells.shape
    hb, wb = -(-h // f), -(-w // f)
    out = np.zeros((hb, wb), np.int64)
    for by in range(hb):
        for bx in range(wb):
            for y in range(max(by - r, 0) * f, min((by + r + 1) * f, h)):
                for x in range(max(bx - r, 0) * f, min((bx + r + 1) * f, w)):
                    out[by, bx] += bool(cells[y, x])
    return out


@pytest.mark.parametrize(("f", "r"), [(1, 0), (1, 3), (2, 2), (2, 5)])
def test_box_sums_matches_its_plain_twin(f, r):
    cells = np.random.default_rng(f * 10 + r).random((23, 17)) < 0.2
    np.testing.assert_array_equal(box_sums(cells, f, r), box_sums_reference(cells, f, r))


def _room() -> OccupancyGrid:
    # 4 x 4 m at 5 cm, every cell seen free inside a ring of wall, so that
    # no frontier is left; a 1 m wide unknown block outside the top wall
    grid = OccupancyGrid((100, 80), 0.05, (0.0, 0.0))
    grid.counts[:80, :, 1] = 3
    grid.counts[0, :, 0] = grid.counts[79, :, 0] = 3
    grid.counts[:80, 0, 0] = grid.counts[:80, 79, 0] = 3
    return grid


def _obs(x: float, y: float) -> np.ndarray:
    return np.concatenate([np.full(80, 10.0), [x, y, 0.0]]).astype(np.float32)


def _chooser(grid, sweep: float, merge: int = 1) -> Chooser:
    cfg = ChooserConfig(sweep=sweep, safety_keep=0.0, replan_every=2, merge=merge)
    return Chooser(lambda: grid, cfg, 80, LinearScorer(info_gain_weights(0.2)))


def test_gap_cells_are_unknown_cells_beside_seen_floor():
    grid = _room()
    grid.counts[40, 60] = 0  # a gap between beams on the floor
    grid.counts[79, 30] = 0  # a wall face never hit: the unknown outside behind it
    gaps, known, walls = gap_targets(grid.counts, 0.25, grid.occupied_threshold)
    assert set(zip(*np.nonzero(gaps), strict=True)) == {(40, 60), (79, 30)}
    assert walls[0, 5] and not known[90, 5]


def test_without_a_sweep_the_chooser_stops_where_no_frontier_is_left():
    grid = _room()
    grid.counts[60:70:3, 60:70:3] = 0  # 16 single gaps: no frontier of 0.5 m
    chooser = _chooser(grid, 0.0)
    chooser(_obs(1.0, 1.0))
    assert chooser.finished and chooser.goal_xy is None


@pytest.mark.parametrize("merge", [1, 2])  # the shipped explorer plans on 10 cm cells
def test_the_sweep_drives_to_the_gaps_and_stops_once_it_came_near(merge):
    grid = _room()
    grid.counts[60:70:3, 60:70:3] = 0  # 16 gap cells round (3.2, 3.2) m, 0.04 m2
    chooser = _chooser(grid, 0.02, merge)
    chooser(_obs(1.0, 1.0))
    assert not chooser.finished
    gx, gy = chooser.goal_xy
    assert np.hypot(gx - 3.2, gy - 3.2) < 2.0  # within the scan's range of them
    assert chooser.sweeping == pytest.approx((gx, gy), abs=0.1)
    # the robot there (its scan did not fill them: the map is held): no
    # viewpoint within REACHED_M of the one reached is chosen again
    at = _obs(gx, gy)
    for _ in range(40):
        chooser(at)
        if chooser.finished:
            break
        if chooser.goal_xy is not None:
            at = _obs(*chooser.goal_xy)
    assert chooser.reached and chooser.finished
    pts = np.array(chooser.reached)
    assert (np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1)) + np.eye(len(pts)) * 9
            >= REACHED_M).all()  # fmt: skip


def test_the_unseen_outside_behind_a_wall_face_is_not_a_gain():
    # one unknown face cell of the top wall opens onto the 1 m unknown block
    # outside: a scan through it sees that one gap cell, not the block (its
    # rays stop at the first unknown cell that is not a gap)
    grid = _room()
    grid.counts[79, 40] = 0
    gaps, known, walls = gap_targets(grid.counts, 0.25, grid.occupied_threshold)
    stops = walls | ~(known | gaps)
    assert visible_unknown(~gaps, stops, 60, 40, SWEEP_RAYS, SWEEP_RANGE / 0.05) == 1
    assert visible_unknown(~known, walls, 60, 40, SWEEP_RAYS, SWEEP_RANGE / 0.05) > 5  # unstopped
    chooser = _chooser(grid, 3 * 0.05**2)  # 3 cells: not worth a trip
    chooser(_obs(2.0, 3.0))
    assert chooser.finished and not chooser.reached


def test_gaps_behind_a_wall_do_not_end_the_sweep_before_the_ones_in_view():
    # a 10 x 10 m flat cut by a wall at y = 5 m with a door at its right end;
    # gaps a few cells behind the wall's far face fill the squares of every
    # cell along its near side, which sees none of them; the ones that count
    # lie in view from the far side only
    grid = OccupancyGrid((200, 200), 0.05, (0.0, 0.0))
    grid.counts[:, :, 1] = 3
    grid.counts[0, :, 0] = grid.counts[199, :, 0] = 3
    grid.counts[:, 0, 0] = grid.counts[:, 199, 0] = 3
    grid.counts[99:101, :186, 0] = 3  # the wall, the door beyond x = 9.3 m
    grid.counts[102:110:2, 4:180:3] = 0  # gaps 0.1-0.5 m behind it
    chooser = _chooser(grid, 0.02)
    chooser(_obs(1.0, 1.0))
    assert not chooser.finished and chooser.goal_xy[1] > 5.0  # beyond the wall


def test_a_negative_sweep_is_refused():
    with pytest.raises(ConfigError, match="sweep"):
        ChooserConfig(sweep=-0.1)


def test_train_explorer_refuses_a_negative_sweep_before_it_collects():
    from curiosity_mapper.explorer_train import resolve

    with pytest.raises(ConfigError, match="chooser.sweep"):
        resolve("explorer-rbpf", ["chooser.sweep=-0.1"])
