import numpy as np
import pytest
import yaml
from PIL import Image

from curiosity_mapper.common.apartments import (
    BUILTIN_PLANS,
    FLOOR_AREA_M2,
    generate_apartment,
    generate_plan,
)
from curiosity_mapper.common.catalog import resolve_world
from curiosity_mapper.common.planning import wall_distance
from curiosity_mapper.common.world import (
    AUTO_CLEARANCE_M,
    BUILTIN_DIR,
    BUILTIN_WORLDS,
    FREE,
    OCCUPIED,
    UNKNOWN,
    World,
    WorldError,
    load_world,
    save_world,
)


@pytest.mark.parametrize("name", BUILTIN_WORLDS)
def test_builtin_worlds_have_the_papers_floor_areas(name):
    world = resolve_world(name)
    assert abs(world.floor_area() / FLOOR_AREA_M2[name] - 1) < 0.03
    assert world.starts.shape == (4, 3)
    # every room is reachable: the reachable floor is all the free floor
    assert world.reachable().sum() == (world.cells == FREE).sum()
    assert world.resolution == 0.05


@pytest.mark.parametrize(
    "name,area,sha",
    [("aws-small-house", 155.8, "4406c72e26c2ef74"), ("aws-bookstore", 154.4, "33789315d0dcbfdb")],
)
def test_the_real_maps_load_by_name_with_four_starts_in_one_floor(name, area, sha):
    import hashlib

    world = resolve_world(name)
    assert world.name == name and world.starts.shape == (4, 3) and world.resolution == 0.05
    assert world.floor_area() == pytest.approx(area, abs=0.5)
    # the image is the robot's map byte for byte (a SLAM map, with its noise)
    pgm = (BUILTIN_DIR / f"{name}.pgm").read_bytes()
    assert pgm.startswith(b"P5\n# CREATOR: map_saver.cpp")
    assert hashlib.sha256(pgm).hexdigest()[:16] == sha  # the upstream file's
    # every start is on the floor the first one reaches
    reach = world.reachable()
    for x, y, _ in world.starts:
        iy = int((y - world.origin[1]) / world.resolution)
        ix = int((x - world.origin[0]) / world.resolution)
        assert reach[iy, ix]


def test_shipped_map_files_match_their_plans():
    for name, plan in BUILTIN_PLANS.items():
        built = plan().rasterize()
        shipped = resolve_world(name)
        assert np.array_equal(built.cells, shipped.cells), (
            f"{name}: run `curiosity-mapper worlds build`"
        )
        np.testing.assert_allclose(built.starts, shipped.starts, atol=1e-4)


def test_env1_first_start_is_the_middle_of_the_bottom_left_room():
    plan = BUILTIN_PLANS["env1"]()
    bottom_left = min(plan.rooms.values(), key=lambda r: r[0] + r[1])
    x0, y0, x1, y1 = bottom_left
    assert (x0, y0) == (0.0, 0.0)
    start = resolve_world("env1").starts[0]
    assert start[0] == pytest.approx((x0 + x1) / 2) and start[1] == pytest.approx((y0 + y1) / 2)


def test_footprint_is_reachable_free_plus_touching_walls():
    cells = np.full((7, 9), OCCUPIED, dtype=np.int8)
    cells[2:5, 2:5] = FREE  # a room
    cells[2:5, 7] = FREE  # a separate pocket, not reachable
    world = World("t", cells, 1.0, (0.0, 0.0), np.array([[3.5, 3.5, 0.0]]))
    fp = world.footprint()
    assert fp[2:5, 2:5].all() and not fp[2:5, 7].any()
    assert fp[1:6, 1:6].sum() == 25  # the room plus its ring of walls, corners included
    assert fp.sum() == 25
    assert world.floor_area() == 9.0


def _write_map(tmp_path, img: np.ndarray, **meta):
    Image.fromarray(img).save(tmp_path / "m.pgm")
    doc = {
        "image": "m.pgm",
        "resolution": 0.1,
        "origin": [-1.0, -2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    doc.update(meta)
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(doc))
    return tmp_path / "m.yaml"


def test_load_map_server_yaml_flips_rows_and_thresholds(tmp_path):
    img = np.full((10, 20), 254, dtype=np.uint8)
    img[0, :] = 0  # top row of the image = walls at the top of the map
    img[5, 5] = 205  # unknown grey
    world = load_world(_write_map(tmp_path, img, starts=[[0.0, -1.5, 0.5]]))
    assert world.shape == (10, 20)
    assert (world.cells[-1, :] == OCCUPIED).all() and (world.cells[0, :] == FREE).all()
    assert world.cells[4, 5] == UNKNOWN and world.solid[4, 5] == 1
    assert world.origin == (-1.0, -2.0)
    np.testing.assert_allclose(world.starts, [[0.0, -1.5, 0.5]])


def test_negate_and_png(tmp_path):
    img = np.zeros((8, 8), dtype=np.uint8)  # with negate, black = free
    img[:, 0] = 255
    Image.fromarray(img).save(tmp_path / "m.png")
    path = _write_map(tmp_path, img, image="m.png", negate=1)
    world = load_world(path)
    assert (world.cells[:, 0] == OCCUPIED).all() and (world.cells[:, 1:] == FREE).all()
    assert world.starts.shape == (1, 3)  # derived: the free cell farthest from walls


@pytest.mark.parametrize("name", ["aws-small-house", "aws-bookstore"])
def test_a_map_without_starts_gets_the_shipped_maps_rule(tmp_path, name):
    # The shipped real maps' four starts were made by the rule load_world now
    # applies to every map that declares none: stripped of them, a copy gets
    # them back (to the YAML's two decimals).
    doc = yaml.safe_load((BUILTIN_DIR / f"{name}.yaml").read_text())
    shipped = np.array(doc.pop("starts"))
    (tmp_path / doc["image"]).write_bytes((BUILTIN_DIR / doc["image"]).read_bytes())
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(doc))
    world = load_world(tmp_path / "m.yaml")
    np.testing.assert_allclose(world.starts, shipped, atol=0.0051)


def test_derived_starts_are_spread_over_reachable_floor_away_from_walls(tmp_path):
    # A 3 x 7 m room in two halves with a door, at 10 cm; the image's outside
    # is drawn free, 2.4 m wide: deeper than the halves (1.5 m) from the
    # walls alone, shallower once the image's edge counts as a wall.
    img = np.full((79, 119), 254, dtype=np.uint8)
    img[24:55, 24] = img[24:55, 94] = img[24, 24:95] = img[54, 24:95] = 0
    img[24:55, 59] = 0
    img[35:44, 59] = 254
    world = load_world(_write_map(tmp_path, img))
    assert world.starts.shape == (4, 3)
    reach = world.reachable(0)
    clear = wall_distance(world.solid, world.resolution, 100)
    cells = [world.cell_of(x, y) for x, y, _ in world.starts]
    assert all(reach[iy, ix] for ix, iy in cells)  # all in one connected floor
    assert all(clear[iy, ix] >= AUTO_CLEARANCE_M for ix, iy in cells[1:])
    # the first start is inside the room, not in the free border round it
    ix0, iy0 = cells[0]
    assert 24 < ix0 < 94 and 24 < iy0 < 54
    xy = world.starts[:, :2]
    gaps = [np.hypot(*(xy[i] - xy[j])) for i in range(4) for j in range(i)]
    assert min(gaps) > 1.5  # spread out, not a cluster


def _room_in_free_image(gap: bool = False) -> np.ndarray:
    """A 3 x 3 m room drawn in a 4 x 4 m image (10 cm) whose outside is free;
    ``gap``: a hole in its left wall joins the outside to the room."""
    img = np.full((40, 40), 254, dtype=np.uint8)
    img[5:35, 5] = img[5:35, 34] = img[5, 5:35] = img[34, 5:35] = 0
    if gap:
        img[20, 5] = 254
    return img


def test_a_map_whose_floor_runs_to_its_edge_is_told_apart(tmp_path):
    img = _room_in_free_image()
    inside = [[-1.0 + 2.0, -2.0 + 2.0, 0.0]]
    outside = [[-1.0 + 0.2, -2.0 + 0.2, 0.0]]
    assert not load_world(_write_map(tmp_path, img, starts=inside)).open_to_edge(0)
    assert load_world(_write_map(tmp_path, img, starts=outside)).open_to_edge(0)
    img = _room_in_free_image(gap=True)  # the outside is one floor with the room
    assert load_world(_write_map(tmp_path, img, starts=inside)).open_to_edge(0)


def test_evaluate_warns_of_a_map_open_to_its_edge(tmp_path):
    from curiosity_mapper.actors.env import EnvConfig
    from curiosity_mapper.evaluate import evaluate

    img = _room_in_free_image(gap=True)
    lines = []
    path = _write_map(tmp_path, img, starts=[[1.0, 0.0, 0.0]])
    evaluate(
        "random", [str(path)], 1, 1, None, EnvConfig(max_actions=3), log=lines.append, poses="truth"
    )
    assert any("warning" in line and "runs to the map's edge" in line for line in lines)


def test_save_and_load_round_trip(tmp_path):
    world = resolve_world("env2")
    back = load_world(save_world(world, tmp_path / "copy.yaml"))
    assert np.array_equal(back.cells, world.cells)
    np.testing.assert_allclose(back.starts, world.starts, atol=1e-4)
    assert back.floor_area() == pytest.approx(world.floor_area())


def _file(name: str, text: str | None):
    def make(folder):
        if text is not None:
            (folder / name).write_text(text)
        return folder / name

    return make


@pytest.mark.parametrize(
    "setup, message",
    [
        (_file("none.yaml", None), "not found"),
        (_file("bad.yaml", "image: [unclosed"), "not valid YAML"),
        (_file("list.yaml", "- 1\n- 2\n"), "expected a YAML mapping"),
        (_file("k.yaml", "image: m.pgm\nresolution: 0.05\n"), "missing key"),
    ],
)
def test_clear_errors_for_bad_files(tmp_path, setup, message):
    with pytest.raises(WorldError, match=message):
        load_world(setup(tmp_path))


def test_error_for_an_image_that_is_not_an_image(tmp_path):
    path = _write_map(tmp_path, np.full((5, 5), 254, np.uint8))
    (tmp_path / "m.pgm").write_text("this is not a picture")
    with pytest.raises(WorldError, match="not a readable PGM/PNG"):
        load_world(path)


def test_error_for_a_missing_image(tmp_path):
    path = _write_map(tmp_path, np.full((5, 5), 254, np.uint8), image="elsewhere.pgm")
    with pytest.raises(WorldError, match="image file not found"):
        load_world(path)


def test_error_for_a_start_inside_a_wall_or_outside(tmp_path):
    img = np.full((10, 10), 254, dtype=np.uint8)
    img[:, :3] = 0
    with pytest.raises(WorldError, match="inside a wall"):
        load_world(_write_map(tmp_path, img, starts=[[-0.85, -1.5, 0.0]]))
    with pytest.raises(WorldError, match="outside the map"):
        load_world(_write_map(tmp_path, img, starts=[[50.0, 0.0, 0.0]]))
    with pytest.raises(WorldError, match="list of"):
        load_world(_write_map(tmp_path, img, starts=[[0.0, 0.0]]))


def test_unknown_world_name_says_what_is_available():
    with pytest.raises(WorldError, match="env1, env2, env3"):
        resolve_world("env9")


def test_procedural_apartments_are_seeded_and_in_range():
    a, b = generate_apartment(7), generate_apartment(7)
    assert np.array_equal(a.cells, b.cells)
    c = generate_apartment(8)
    assert a.cells.shape != c.cells.shape or not np.array_equal(a.cells, c.cells)
    for seed in range(12):
        plan = generate_plan(seed, (40.0, 60.0))
        world = plan.rasterize()
        assert 40.0 <= world.floor_area() <= 60.0
        assert len(plan.rooms) >= 5  # hallway + at least 2 rooms per side
        assert world.reachable().sum() == (world.cells == FREE).sum()
        assert len(world.starts) == 4
    assert resolve_world("procedural:3").floor_area() == generate_apartment(3).floor_area()
    with pytest.raises(ValueError):
        generate_plan(0, (80.0, 20.0))


def test_flats_are_seeded_varied_and_every_cell_reachable():
    from curiosity_mapper.common.apartments import generate_flat, generate_flat_plan

    assert np.array_equal(generate_flat(5).cells, generate_flat(5).cells)
    areas, furnished, open_plans, widths = [], 0, 0, set()
    for seed in range(40):
        plan = generate_flat_plan(seed)
        world = plan.rasterize()
        assert world.reachable().sum() == (world.cells == FREE).sum(), seed
        assert 1 <= len(world.starts) <= 4 and world.name == f"flat:{seed}"
        areas.append(world.floor_area())
        furnished += bool(plan.obstacles)
        for d in plan.doors:
            span = max(d[2] - d[0], d[3] - d[1])
            widths.add(round(span, 2))
            open_plans += span > 1.2
    assert min(areas) >= 30 and max(areas) <= 125 and max(areas) - min(areas) > 40
    assert furnished >= 10 and open_plans >= 3
    assert {w for w in widths if w <= 1.0} >= {0.8, 0.9, 1.0}  # doors of 0.8-1.0 m


def test_flat_seed_splits_are_disjoint_and_expand_for_evaluation():
    from curiosity_mapper.common.catalog import SPLITS, expand_worlds, is_pool, split_of

    test, val, final = (set(SPLITS[k]) for k in ("test", "validation", "final"))
    assert not test & val and not final & (test | val) and len(final) == 200
    assert split_of(0) == "test" and split_of(150) == "validation" and split_of(500) == "final"
    assert split_of(699) == "final" and split_of(300) == split_of(999) == "reserved"
    assert split_of(5000) == "train" and split_of(-1) == "none"
    assert expand_worlds("flat:final:2") == ["flat:500", "flat:501"]
    assert resolve_world("flat:300").name == "flat:300"  # reserved, still loadable
    assert expand_worlds("env2, flat:validation:3") == ["env2", "flat:100", "flat:101", "flat:102"]
    assert len(expand_worlds("flat:test")) == 100
    with pytest.raises(WorldError, match="1..100"):
        expand_worlds("flat:test:0")
    with pytest.raises(WorldError, match="flat:SEED"):
        resolve_world("flat:tests")
    assert is_pool("flat:train") and not is_pool("flat:3")
    rng = np.random.default_rng(0)
    drawn = {resolve_world("flat:train", rng).name for _ in range(5)}
    assert len(drawn) == 5 and all(split_of(int(n.split(":")[1])) == "train" for n in drawn)


def test_an_env_on_the_training_pool_draws_a_new_flat_every_episode():
    import curiosity_mapper.actors  # noqa: F401
    from curiosity_mapper.actors.env import ApartmentExploreEnv

    env = ApartmentExploreEnv(world="flat:train", start="random")
    names = []
    for seed in (1, 2, 1):
        env.reset(seed=seed)
        names.append(env.world.name)
        assert env.sim.world is env.world
    assert names[0] != names[1] and names[0] == names[2]  # seeded: the same draw again
    env.reset(options={"world": "env1"})
    assert env.world.name == "env1"
