"""The oracle reference tour and the lower bound, on hand-drawn worlds, and the
line-of-sight kernels they stand on against their plain twins."""

import numpy as np
import pytest

from curiosity_mapper import reference_tour
from curiosity_mapper.common.sight import (
    first_sight_sweep,
    first_sight_sweep_reference,
    seen_targets,
    sees,
    sees_reference,
)
from curiosity_mapper.common.world import FREE, OCCUPIED, World, WorldError

RES = 0.05


def world_from(rows: list[str], starts: list[tuple[float, float]]) -> World:
    """A world from a picture scaled up: each character is a 0.25 m square
    (5 x 5 cells), '#' wall, '.' free; the first row is the top."""
    pic = np.array([list(r) for r in rows[::-1]])
    cells = np.where(pic == "#", OCCUPIED, FREE).astype(np.int8)
    cells = np.kron(cells, np.ones((5, 5), np.int8))
    return World("drawn", cells, RES, (0.0, 0.0), np.array([[x, y, 0.0] for x, y in starts]))


# A room of 4 x 2.5 m.
ROOM = world_from(["#" * 18] + ["#" + "." * 16 + "#"] * 10 + ["#" * 18], [(1.0, 1.0)])

# A room on the left, a corridor along the bottom, a far room at the top right
# that only its own door sees into.
FLAT = world_from(
    [
        "########################",
        "#.......#######........#",
        "#.......#######........#",
        "#.......#######........#",
        "#.......#######........#",
        "#.......#######........#",
        "#.......###########..###",
        "#......................#",
        "#......................#",
        "########################",
    ],
    [(0.6, 1.8)],
)


def random_solid(rng, max_side=28):
    h, w = rng.integers(3, max_side, 2)
    return (rng.random((h, w)) < rng.uniform(0.0, 0.4)).astype(np.uint8)


@pytest.mark.parametrize("seed", range(3))
def test_line_of_sight_kernel_equals_its_twin(seed):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        solid = random_solid(rng)
        h, w = solid.shape
        for _ in range(60):
            ay, by = (int(v) for v in rng.integers(0, h, 2))
            ax, bx = (int(v) for v in rng.integers(0, w, 2))
            if rng.random() < 0.3:  # exact diagonals pass through corners
                d = min(h - 1 - ay, w - 1 - ax)
                by, bx = ay + d, ax + d
            assert sees(solid, ay, ax, by, bx) == sees_reference(solid, ay, ax, by, bx)


def test_corners_stay_closed_only_between_two_solid_cells():
    solid = np.zeros((3, 3), np.uint8)
    solid[0, 1] = 1  # one cell beside the corner the diagonal passes
    assert sees(solid, 0, 0, 1, 1) and sees(solid, 0, 0, 2, 2)
    solid[1, 0] = 1  # both: a diagonal wall
    assert not sees(solid, 0, 0, 1, 1)
    solid[:] = 0
    solid[1, 1] = 1
    assert sees(solid, 0, 0, 1, 1) and not sees(solid, 0, 0, 2, 2)  # a wall is seen, not through


def test_seen_targets_with_its_caches_equals_the_twin():
    rng = np.random.default_rng(7)
    for _ in range(15):
        solid = random_solid(rng, 40)
        ty, tx = (a.astype(np.int64) for a in np.nonzero(np.ones(solid.shape)))
        for _ in range(3):
            vy, vx = int(rng.integers(0, solid.shape[0])), int(rng.integers(0, solid.shape[1]))
            reach = float(rng.uniform(2.0, 40.0))
            out = np.zeros(len(ty), np.uint8)
            seen_targets(solid, vy, vx, ty, tx, reach, out)
            want = [
                (y - vy) ** 2 + (x - vx) ** 2 <= reach**2 and sees_reference(solid, vy, vx, y, x)
                for y, x in zip(ty, tx, strict=True)
            ]
            np.testing.assert_array_equal(out.astype(bool), want)


def test_the_banded_sweep_finds_the_viewpoint_the_plain_order_does():
    rng = np.random.default_rng(3)
    for _ in range(10):
        solid = random_solid(rng, 22)
        vy, vx = (a.astype(np.int64) for a in np.nonzero(solid == 0))
        order = rng.permutation(len(vy))
        vy, vx = vy[order], vx[order]
        ty, tx = (a.astype(np.int64) for a in np.nonzero(np.ones(solid.shape)))
        for need in (1, len(ty) // 2, int(0.9 * len(ty)), len(ty) + 1):
            got = first_sight_sweep(solid, vy, vx, ty, tx, 12.0, need, 3)
            assert tuple(got) == first_sight_sweep_reference(solid, vy, vx, ty, tx, 12.0, need)


def test_a_room_seen_whole_from_the_start_needs_no_travel():
    bound = reference_tour.lower_bound(ROOM, ROOM.starts[0])
    tour = reference_tour.oracle_tour(ROOM, ROOM.starts[0])
    assert bound["length_m"] == 0.0
    assert tour["length_m"] == 0.0 and tour["viewpoints"] == 0
    corners = 4  # a wall cell touching the floor only at a corner: no ray enters it
    assert tour["coverage"] == 1.0 - corners / (ROOM.footprint_cells())


def test_the_tour_reaches_the_far_room_and_the_bound_stays_below_it():
    bound = reference_tour.lower_bound(FLAT, FLAT.starts[0])
    tour = reference_tour.oracle_tour(FLAT, FLAT.starts[0])
    assert 0.0 < bound["length_m"] <= tour["length_m"]
    assert tour["coverage"] >= 0.95 and tour["viewpoints"] >= 1
    far_room = [(x, y) for x, y in tour["waypoints"] if x > 3.75 and y > 1.0]  # inside its walls
    assert far_room, tour["waypoints"]
    # The far room is 4 m of corridor away: no 95 % path can skip it.
    assert bound["length_m"] > 2.5


def test_results_are_cached_and_deterministic():
    reference_tour._CACHE.clear()
    first = reference_tour.oracle_tour(FLAT, FLAT.starts[0])
    first["length_m"] = -1.0  # a caller's copy: the cache keeps its own
    again = reference_tour.oracle_tour(FLAT, FLAT.starts[0])
    assert (
        again["length_m"] > 0
        and again["seconds"] == reference_tour.oracle_tour(FLAT, FLAT.starts[0])["seconds"]
    )
    reference_tour._CACHE.clear()
    fresh = reference_tour.oracle_tour(FLAT, FLAT.starts[0])
    assert {k: v for k, v in fresh.items() if k != "seconds"} == {
        k: v for k, v in again.items() if k != "seconds"
    }
    other = reference_tour.lower_bound(FLAT, (3.0, 0.4, 0.0))  # another start, another figure
    assert other["length_m"] != reference_tour.lower_bound(FLAT, FLAT.starts[0])["length_m"]


def test_a_start_inside_a_wall_is_refused():
    with pytest.raises(WorldError, match="not in a free cell"):
        reference_tour.lower_bound(FLAT, (0.1, 0.1, 0.0))
