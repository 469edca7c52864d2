"""Apartment floor plans: the three built-in worlds and a seeded generator.

A plan is a set of axis-aligned rooms (free rectangles, metres) separated by
wall gaps, plus doors (free rectangles spanning a wall gap). Everything not
carved is wall. The built-in layouts follow typical Dutch flats: living room
and kitchen on one facade, bedrooms and bathroom on the other, a hallway in
between; furniture-free, as in the paper.

``python -m common.apartments`` (or ``curiosity-mapper worlds build``) rewrites
the shipped map files under ``common/maps/``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.world import (
    BUILTIN_DIR,
    FREE,
    OCCUPIED,
    World,
    save_world,
    validate_starts,
)

RESOLUTION = 0.05
MARGIN = 0.5  # metres of solid map around the interior (exterior wall + outside)
DOOR = 0.9  # door width, metres
WALL = 0.1  # interior wall thickness, metres


@dataclass
class Plan:
    """Rooms and doors in metres; interior starts at (0, 0)."""

    name: str
    rooms: dict[str, tuple[float, float, float, float]]
    doors: list[tuple[float, float, float, float]] = field(default_factory=list)
    starts: list[tuple[float, float, float]] = field(default_factory=list)
    # Solid rectangles put back after carving (furniture-like obstacles).
    obstacles: list[tuple[float, float, float, float]] = field(default_factory=list)

    def room_centre(self, room: str) -> tuple[float, float]:
        x0, y0, x1, y1 = self.rooms[room]
        return (x0 + x1) / 2, (y0 + y1) / 2

    def rasterize(self, resolution: float = RESOLUTION) -> World:
        xs = [r[2] for r in self.rooms.values()]
        ys = [r[3] for r in self.rooms.values()]
        width, height = max(xs) + 2 * MARGIN, max(ys) + 2 * MARGIN
        cols, rows = round(width / resolution), round(height / resolution)
        cells = np.full((rows, cols), OCCUPIED, dtype=np.int8)

        def carve(rect: tuple[float, float, float, float], value: int = FREE) -> None:
            x0, y0, x1, y1 = rect
            c0, c1 = round((x0 + MARGIN) / resolution), round((x1 + MARGIN) / resolution)
            r0, r1 = round((y0 + MARGIN) / resolution), round((y1 + MARGIN) / resolution)
            cells[r0:r1, c0:c1] = value

        for rect in self.rooms.values():
            carve(rect)
        for rect in self.doors:
            carve(rect)
        for rect in self.obstacles:
            carve(rect, OCCUPIED)
        world = World(
            name=self.name,
            cells=cells,
            resolution=resolution,
            origin=(-MARGIN, -MARGIN),
            starts=np.array(self.starts, dtype=np.float64),
        )
        validate_starts(world)
        return world


def hdoor(x: float, y_wall: float, width: float = DOOR) -> tuple[float, float, float, float]:
    """Door through a horizontal wall whose lower face is at ``y_wall``, left edge at ``x``."""
    return (x, y_wall - 0.02, x + width, y_wall + WALL + 0.02)


def vdoor(x_wall: float, y: float, width: float = DOOR) -> tuple[float, float, float, float]:
    """Door through a vertical wall whose left face is at ``x_wall``, bottom edge at ``y``."""
    return (x_wall - 0.02, y, x_wall + WALL + 0.02, y + width)


def env1_plan() -> Plan:
    """65 m2: hallway across the flat, living room + kitchen + bathroom below it,
    two bedrooms and a WC above. Start 0 is the middle of the bottom-left room."""
    rooms = {
        "living": (0.0, 0.0, 4.6, 3.8),
        "kitchen": (4.7, 0.0, 7.2, 3.8),
        "bathroom": (7.3, 0.0, 8.4, 3.8),
        "hallway": (0.0, 3.9, 8.4, 5.0),
        "bedroom1": (0.0, 5.1, 3.4, 8.1),
        "wc": (3.5, 5.1, 4.6, 8.1),
        "bedroom2": (4.7, 5.1, 8.4, 8.1),
    }
    doors = [
        hdoor(1.6, 3.8),  # living - hallway
        hdoor(5.6, 3.8),  # kitchen - hallway
        hdoor(7.4, 3.8),  # bathroom - hallway
        hdoor(1.2, 5.0),  # hallway - bedroom1
        hdoor(3.6, 5.0),  # hallway - wc
        hdoor(6.0, 5.0),  # hallway - bedroom2
        vdoor(4.6, 0.8, 1.6),  # wide opening living - kitchen
    ]
    plan = Plan("env1", rooms, doors)
    plan.starts = [
        (*plan.room_centre("living"), 0.0),
        (*plan.room_centre("bedroom2"), np.pi),
        (*plan.room_centre("kitchen"), np.pi / 2),
        (*plan.room_centre("bedroom1"), -np.pi / 2),
    ]
    return plan


def env2_plan() -> Plan:
    """68.5 m2: a hallway running front to back, living room and bedroom on the
    left, kitchen, bathroom and a second bedroom on the right."""
    rooms = {
        "living": (0.0, 0.0, 4.2, 4.5),
        "bedroom1": (0.0, 4.6, 4.2, 7.9),
        "hallway": (4.3, 0.0, 5.4, 7.9),
        "kitchen": (5.5, 0.0, 9.0, 2.8),
        "bathroom": (5.5, 2.9, 9.0, 4.9),
        "bedroom2": (5.5, 5.0, 9.0, 7.9),
    }
    doors = [
        vdoor(4.2, 1.8),  # living - hallway
        vdoor(4.2, 6.0),  # bedroom1 - hallway
        vdoor(5.4, 0.9),  # hallway - kitchen
        vdoor(5.4, 3.4),  # hallway - bathroom
        vdoor(5.4, 6.2),  # hallway - bedroom2
        hdoor(0.6, 4.5, 1.2),  # living - bedroom1
    ]
    plan = Plan("env2", rooms, doors)
    plan.starts = [
        (*plan.room_centre("living"), 0.0),
        (*plan.room_centre("bedroom2"), np.pi),
        (*plan.room_centre("kitchen"), np.pi / 2),
        (*plan.room_centre("bedroom1"), -np.pi / 2),
    ]
    return plan


def env3_plan() -> Plan:
    """75 m2: two bedrooms and a bathroom along the bottom facade, a hallway,
    and a large living room open to a kitchen, with a utility room, on top."""
    rooms = {
        "bedroom1": (0.0, 0.0, 3.6, 3.4),
        "bathroom": (3.7, 0.0, 5.6, 3.4),
        "bedroom2": (5.7, 0.0, 9.0, 3.4),
        "hallway": (0.0, 3.5, 9.0, 4.6),
        "living": (0.0, 4.7, 6.0, 8.7),
        "utility": (6.1, 4.7, 9.0, 6.0),
        "kitchen": (6.1, 6.1, 9.0, 8.7),
    }
    doors = [
        hdoor(1.4, 3.4),  # bedroom1 - hallway
        hdoor(4.2, 3.4),  # bathroom - hallway
        hdoor(7.0, 3.4),  # bedroom2 - hallway
        hdoor(2.5, 4.6, 1.2),  # hallway - living
        hdoor(7.6, 4.6),  # hallway - utility
        vdoor(6.0, 6.6, 1.6),  # wide opening living - kitchen
    ]
    plan = Plan("env3", rooms, doors)
    plan.starts = [
        (*plan.room_centre("living"), 0.0),
        (*plan.room_centre("bedroom2"), np.pi / 2),
        (*plan.room_centre("kitchen"), np.pi),
        (*plan.room_centre("bedroom1"), np.pi / 2),
    ]
    return plan


BUILTIN_PLANS = {"env1": env1_plan, "env2": env2_plan, "env3": env3_plan}
FLOOR_AREA_M2 = {"env1": 65.0, "env2": 68.5, "env3": 75.0}


def _q(v: float) -> float:
    """Snap to the grid so room edges fall on cell boundaries."""
    return round(v / RESOLUTION) * RESOLUTION


def _split(rng: np.random.Generator, length: float, parts: int, minimum: float) -> list[float]:
    """Cut ``length`` into ``parts`` pieces of at least ``minimum`` (plus walls)."""
    spare = length - parts * minimum - (parts - 1) * WALL
    weights = rng.dirichlet(np.full(parts, 2.0))
    sizes = [minimum + spare * w for w in weights]
    edges, x = [0.0], 0.0
    for s in sizes[:-1]:
        x += s
        edges.append(_q(x))
        x += WALL
        edges.append(_q(x))
    edges.append(_q(length))
    return edges


def generate_plan(
    seed: int, area_range: tuple[float, float] = (50.0, 90.0), max_tries: int = 50
) -> Plan:
    """A seeded apartment: a hallway across the flat with rooms on both sides,
    one door from each room to the hallway, sometimes a door between rooms.

    The floor area (rooms + hallway + doors) lands within ``area_range``.
    """
    lo, hi = area_range
    if not (10.0 <= lo <= hi):
        raise ConfigError(f"area range must satisfy 10 <= min <= max, got {area_range}")
    rng = np.random.default_rng(seed)
    target = rng.uniform(lo, hi)
    for _ in range(max_tries):
        corridor = _q(rng.uniform(1.0, 1.4))
        aspect = rng.uniform(1.0, 1.6)
        n_low, n_high = int(rng.integers(2, 4)), int(rng.integers(2, 5))
        # Interior area ~ floor area plus the wall strips between rooms.
        width = _q(np.sqrt(target * 1.04 * aspect))
        height = _q(target * 1.04 / width)
        depth_low = _q((height - corridor - 2 * WALL) * rng.uniform(0.4, 0.6))
        depth_high = _q(height - corridor - 2 * WALL - depth_low)
        minimum = 1.6
        if min(depth_low, depth_high) < 2.0 or width < max(n_low, n_high) * (minimum + WALL):
            continue
        y_c0 = depth_low + WALL
        y_c1 = _q(y_c0 + corridor)
        y_h0 = y_c1 + WALL
        rooms: dict[str, tuple[float, float, float, float]] = {"hallway": (0.0, y_c0, width, y_c1)}
        doors: list[tuple[float, float, float, float]] = []
        for row, n, (ry0, ry1) in (
            ("low", n_low, (0.0, depth_low)),
            ("high", n_high, (y_h0, _q(y_h0 + depth_high))),
        ):
            edges = _split(rng, width, n, minimum)
            for i in range(n):
                x0, x1 = edges[2 * i], edges[2 * i + 1]
                name = f"{row}{i}"
                rooms[name] = (x0, ry0, x1, ry1)
                dx = _q(rng.uniform(x0 + 0.15, x1 - DOOR - 0.15))
                doors.append(hdoor(dx, ry1) if row == "low" else hdoor(dx, y_c1))
                if i > 0 and rng.random() < 0.3:
                    dy = _q(rng.uniform(ry0 + 0.15, ry1 - DOOR - 0.15))
                    doors.append(vdoor(edges[2 * i - 1], dy))
        plan = Plan(f"procedural:{seed}", rooms, doors)
        if rng.random() < 0.5:  # hallway running the other way
            plan = _transpose(plan)
        world = _with_any_start(plan).rasterize()
        free_cells = int((world.cells == FREE).sum())
        area = world.floor_area(0)
        # Every room must be reachable: all free cells in one component.
        if lo <= area <= hi and int(world.reachable(0).sum()) == free_cells:
            plan.starts = _starts_in_biggest_rooms(plan, rng)
            return plan
    raise ConfigError(f"could not generate an apartment in {area_range} m2 for seed {seed}")


def _rect_area(r: tuple[float, float, float, float]) -> float:
    return (r[2] - r[0]) * (r[3] - r[1])


def _transpose(plan: Plan) -> Plan:
    swap = lambda r: (r[1], r[0], r[3], r[2])  # noqa: E731
    return Plan(
        plan.name,
        {k: swap(r) for k, r in plan.rooms.items()},
        [swap(d) for d in plan.doors],
        [(p[1], p[0], np.pi / 2 - p[2]) for p in plan.starts],
        [swap(o) for o in plan.obstacles],
    )


def plan_floor_area(plan: Plan) -> float:
    """Free floor of the rasterized plan (rooms, hallway, doors), square metres."""
    world = plan.rasterize() if plan.starts else _with_any_start(plan).rasterize()
    return world.floor_area(0)


def _with_any_start(plan: Plan) -> Plan:
    name = next(iter(plan.rooms))
    return Plan(plan.name, plan.rooms, plan.doors, [(*plan.room_centre(name), 0.0)], plan.obstacles)


def generate_apartment(seed: int, area_range: tuple[float, float] = (50.0, 90.0)) -> World:
    """A procedural apartment as a :class:`World` (deterministic in ``seed``)."""
    return generate_plan(seed, area_range).rasterize()


def _overlaps(a, b, pad: float = 0.0) -> bool:
    return a[0] - pad < b[2] and b[0] - pad < a[2] and a[1] - pad < b[3] and b[1] - pad < a[3]


def _furniture(rng, room, doors, count: int) -> list[tuple[float, float, float, float]]:
    """Up to ``count`` boxes standing against the room's walls, clear of its
    doors (0.6 m) and of its centre (where a start may be)."""
    x0, y0, x1, y1 = room
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    centre = (cx - 0.55, cy - 0.55, cx + 0.55, cy + 0.55)
    boxes: list[tuple[float, float, float, float]] = []
    for _ in range(4 * count):
        if len(boxes) == count:
            break
        w, d = rng.uniform(0.4, 1.2), rng.uniform(0.35, 0.7)
        side = int(rng.integers(4))
        if side < 2:  # against the bottom (0) or top (1) wall
            if x1 - x0 < w + 0.2:
                continue
            bx = rng.uniform(x0, x1 - w)
            box = (bx, y0, bx + w, y0 + d) if side == 0 else (bx, y1 - d, bx + w, y1)
        else:  # against the left (2) or right (3) wall
            if y1 - y0 < w + 0.2:
                continue
            by = rng.uniform(y0, y1 - w)
            box = (x0, by, x0 + d, by + w) if side == 2 else (x1 - d, by, x1, by + w)
        box = tuple(_q(v) for v in box)
        if _overlaps(box, centre) or any(_overlaps(box, o, 0.6) for o in doors):
            continue
        if any(_overlaps(box, b, 0.5) for b in boxes):
            continue
        boxes.append(box)
    return boxes


def _flat_row(rng, row, n, span, width, wall_y, minimum, open_room, rooms, doors) -> None:
    """Rooms ``row``0 .. ``row``n-1 side by side across ``span`` (y0, y1), added
    to ``rooms`` with their doors: to the hallway through ``wall_y``, through
    the wall to the room before, or, for ``open_room``, most of that wall gone."""
    ry0, ry1 = span
    edges = _split(rng, width, n, minimum)
    for i in range(n):
        x0, x1 = edges[2 * i], edges[2 * i + 1]
        rooms[f"{row}{i}"] = (x0, ry0, x1, ry1)
        if open_room == (row, i):  # the wall to the hallway mostly gone
            doors.append(hdoor(_q(x0 + 0.3), wall_y, _q(x1 - x0 - 0.6)))
            continue
        door = _q(rng.uniform(0.8, 1.0))
        through = i > 0 and rng.random() < 0.25  # reached through room i - 1
        if through or (i > 0 and rng.random() < 0.25):
            if ry1 - ry0 < door + 0.3:
                continue
            dy = _q(rng.uniform(ry0 + 0.15, ry1 - door - 0.15))
            doors.append(vdoor(edges[2 * i - 1], dy, door))
        if not through:
            if x1 - x0 < door + 0.3:
                continue
            dx = _q(rng.uniform(x0 + 0.15, x1 - door - 0.15))
            doors.append(hdoor(dx, wall_y, door))


def _starts_in_biggest_rooms(plan: Plan, rng) -> list[tuple[float, float, float]]:
    """The centres of the (up to) four biggest rooms, with random headings."""
    biggest = sorted(
        (r for r in plan.rooms if r != "hallway"), key=lambda r: -_rect_area(plan.rooms[r])
    )[:4]
    return [(*plan.room_centre(r), float(rng.uniform(-np.pi, np.pi))) for r in biggest]


def generate_flat_plan(seed: int, max_tries: int = 100) -> Plan:
    """The wider distribution the general explorers train on (``flat:SEED``), as real flats go.

    - 40-110 m2, 2-4 rooms on each side of a hallway 1.0-1.6 m wide that
      runs either way;
    - open plans: a room on one side opens onto the hallway over most of its
      length (the two together are an L or a wide hall);
    - rooms reached through other rooms: a room's only door may lead to its
      neighbour instead of the hallway;
    - door widths 0.8-1.0 m, anywhere along the wall;
    - furniture-like boxes against the walls of some rooms.

    Every free cell is reachable from every other; starts are the centres of
    the biggest rooms (up to four), with random headings.
    """
    rng = np.random.default_rng([17, seed])
    target = rng.uniform(40.0, 110.0)
    for _ in range(max_tries):
        corridor = _q(rng.uniform(1.0, 1.6))
        aspect = rng.uniform(1.0, 1.8)
        n_low, n_high = int(rng.integers(2, 5)), int(rng.integers(2, 5))
        width = _q(np.sqrt(target * 1.04 * aspect))
        height = _q(target * 1.04 / width)
        depth_low = _q((height - corridor - 2 * WALL) * rng.uniform(0.35, 0.65))
        depth_high = _q(height - corridor - 2 * WALL - depth_low)
        minimum = 1.5
        if min(depth_low, depth_high) < 1.8 or width < max(n_low, n_high) * (minimum + WALL):
            continue
        y_c0 = depth_low + WALL
        y_c1 = _q(y_c0 + corridor)
        y_h0 = y_c1 + WALL
        rooms: dict[str, tuple[float, float, float, float]] = {"hallway": (0.0, y_c0, width, y_c1)}
        doors: list[tuple[float, float, float, float]] = []
        open_room = (
            ("low" if rng.random() < 0.5 else "high", int(rng.integers(2)))
            if rng.random() < 0.35
            else None
        )
        for row, n, span in (
            ("low", n_low, (0.0, depth_low)),
            ("high", n_high, (y_h0, _q(y_h0 + depth_high))),
        ):
            wall_y = span[1] if row == "low" else y_c1
            _flat_row(rng, row, n, span, width, wall_y, minimum, open_room, rooms, doors)
        plan = Plan(f"flat:{seed}", rooms, doors)
        for name, room in rooms.items():
            if name != "hallway" and rng.random() < 0.6:
                plan.obstacles += _furniture(rng, room, doors, int(rng.integers(1, 4)))
        world = _with_any_start(plan).rasterize()
        free_cells = int((world.cells == FREE).sum())
        if int(world.reachable(0).sum()) != free_cells:
            continue
        plan.starts = _starts_in_biggest_rooms(plan, rng)
        if rng.random() < 0.5:
            plan = _transpose(plan)
        return plan
    raise ConfigError(f"could not generate a flat for seed {seed}")


def generate_flat(seed: int) -> World:
    """``flat:SEED`` as a :class:`World` (deterministic in ``seed``)."""
    return generate_flat_plan(seed).rasterize()


def build_builtin(out_dir: Path = BUILTIN_DIR) -> list[Path]:
    """Rewrite the shipped env1/env2/env3 map files."""
    paths = []
    for name, make in BUILTIN_PLANS.items():
        world = make().rasterize()
        paths.append(save_world(world, out_dir / f"{name}.yaml"))
    return paths


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Write the built-in apartment map files.")
    parser.add_argument("--out", type=Path, default=BUILTIN_DIR, help="output folder")
    args = parser.parse_args(argv)
    for path in build_builtin(args.out):
        print(path)


if __name__ == "__main__":
    main()
