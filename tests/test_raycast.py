import math

import numpy as np
import pytest

from curiosity_mapper.common.raycast import beam_offsets, cast_ray, cast_ray_reference, cast_scan
from tests.conftest import box_world


def closed_form(x, y, a, xmin, xmax, ymin, ymax):
    """Distance from inside an axis-aligned rectangle to its boundary along a."""
    c, s = math.cos(a), math.sin(a)
    ts = []
    if c > 1e-12:
        ts.append((xmax - x) / c)
    if c < -1e-12:
        ts.append((xmin - x) / c)
    if s > 1e-12:
        ts.append((ymax - y) / s)
    if s < -1e-12:
        ts.append((ymin - y) / s)
    return min(ts)


def test_rectangular_room_matches_closed_form():
    world = box_world(60, 40, 0.05, wall=2)  # interior [0.1, 2.9] x [0.1, 1.9]
    rng = np.random.default_rng(0)
    out = np.zeros(80)
    for _ in range(50):
        x, y, th = rng.uniform(0.2, 2.8), rng.uniform(0.2, 1.8), rng.uniform(-np.pi, np.pi)
        cast_scan(
            world.solid, *world.origin, world.resolution, x, y, th, beam_offsets(80), 10.0, out
        )
        expected = [closed_form(x, y, th + o, 0.1, 2.9, 0.1, 1.9) for o in beam_offsets(80)]
        np.testing.assert_allclose(out, expected, atol=1e-9)


def test_max_range_caps_readings():
    world = box_world(400, 40, 0.05)  # 20 m long room
    r = cast_ray(world.solid, 0.0, 0.0, 0.05, 1.0, 1.0, 0.0, 10.0)
    assert r == 10.0
    assert cast_ray(world.solid, 0.0, 0.0, 0.05, 1.0, 1.0, math.pi, 10.0) == pytest.approx(0.9)


def test_inside_a_wall_reads_zero():
    world = box_world()
    assert cast_ray(world.solid, 0.0, 0.0, 0.05, 0.01, 0.01, 0.3, 10.0) == 0.0


def test_numba_kernel_matches_plain_python_twin_on_random_grids():
    rng = np.random.default_rng(1)
    for _ in range(5):
        solid = (rng.random((24, 30)) < 0.12).astype(np.uint8)
        solid[10:14, 12:18] = 0
        for _ in range(20):
            x, y = rng.uniform(12 * 0.1, 18 * 0.1), rng.uniform(10 * 0.1, 14 * 0.1)
            a = rng.uniform(-np.pi, np.pi)
            fast = cast_ray(solid, 0.0, 0.0, 0.1, x, y, a, 2.5)
            slow = cast_ray_reference(solid, 0.0, 0.0, 0.1, x, y, a, 2.5)
            assert fast == pytest.approx(slow, abs=1e-9)


def test_beam_zero_points_ahead():
    offsets = beam_offsets(80)
    assert offsets[0] == 0.0 and offsets[20] == pytest.approx(np.pi / 2)
    assert len(offsets) == 80
