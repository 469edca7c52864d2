"""Worlds: occupancy grids in the ROS map_server format (YAML + PGM/PNG).

Grid convention used everywhere in the project: ``grid[iy, ix]`` with ``iy = 0``
the bottom row (lowest y). Cell ``(ix, iy)`` covers
``[ox + ix*res, ox + (ix+1)*res) x [oy + iy*res, oy + (iy+1)*res)``.
map_server images store the top row first, so loading flips them.

Unknown pixels (between the two thresholds) are solid for the simulator: a
robot never drives into, and a LiDAR never sees through, space the map does not
declare free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from curiosity_mapper.common.errors import CuriosityMapperError

BUILTIN_DIR = Path(__file__).resolve().parent / "maps"
BUILTIN_WORLDS = ("env1", "env2", "env3")
# Robots' SLAM maps of furnished spaces, shipped for validation (maps/README.md):
# real clutter (chair and table legs, shelves) and a scanned map's noise, which
# the generator does not make.
REAL_WORLDS = ("aws-small-house", "aws-bookstore")

FREE, OCCUPIED, UNKNOWN = 0, 100, -1


class WorldError(CuriosityMapperError, ValueError):
    """A world file that cannot be used, with a message saying why."""


@dataclass
class World:
    """A static 2D world: which cells are solid, where the robot may start."""

    name: str
    cells: np.ndarray  # int8 grid of FREE / OCCUPIED / UNKNOWN, row 0 = bottom
    resolution: float
    origin: tuple[float, float]
    starts: np.ndarray  # (K, 3) float64: x, y, theta in the map frame
    solid: np.ndarray = field(init=False, repr=False)  # uint8 0/1, unknown counts as solid
    _footprints: dict = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        self.cells = np.ascontiguousarray(self.cells, dtype=np.int8)
        self.solid = np.ascontiguousarray(self.cells != FREE, dtype=np.uint8)
        self.starts = np.asarray(self.starts, dtype=np.float64).reshape(-1, 3)
        self.origin = (float(self.origin[0]), float(self.origin[1]))
        self.resolution = float(self.resolution)

    @property
    def shape(self) -> tuple[int, int]:
        return self.cells.shape  # (rows, cols)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the grid in metres."""
        h, w = self.shape
        ox, oy = self.origin
        return ox, ox + w * self.resolution, oy, oy + h * self.resolution

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(ix, iy) of the cell containing the point."""
        return (
            math.floor((x - self.origin[0]) / self.resolution),
            math.floor((y - self.origin[1]) / self.resolution),
        )

    def inside(self, ix: int, iy: int) -> bool:
        h, w = self.shape
        return 0 <= ix < w and 0 <= iy < h

    def is_free(self, x: float, y: float) -> bool:
        ix, iy = self.cell_of(x, y)
        return self.inside(ix, iy) and self.cells[iy, ix] == FREE

    def reachable(self, start_index: int = 0) -> np.ndarray:
        """Free cells 4-connected to a start (bool grid)."""
        return self.footprint_parts(start_index)[0]

    def footprint(self, start_index: int = 0) -> np.ndarray:
        """Contract footprint: free cells reachable from the start plus the
        occupied cells 8-touching them (bool grid)."""
        return self.footprint_parts(start_index)[1]

    def footprint_parts(self, start_index: int = 0) -> tuple[np.ndarray, np.ndarray]:
        if start_index not in self._footprints:
            x, y, _ = self.starts[start_index]
            seed = self.cell_of(x, y)
            free = self.cells == FREE
            reach = flood_fill(free, seed)
            self._footprints[start_index] = (reach, reach | (dilate8(reach) & ~free))
        return self._footprints[start_index]

    def open_to_edge(self, start_index: int = 0) -> bool:
        """Whether the floor reachable from the start runs to the grid's edge:
        a map whose outside is drawn free, so that its outside counts as floor."""
        reach = self.reachable(start_index)
        return bool(reach[0].any() or reach[-1].any() or reach[:, 0].any() or reach[:, -1].any())

    def floor_area(self, start_index: int = 0) -> float:
        """Square metres of free floor reachable from the start."""
        return float(self.reachable(start_index).sum()) * self.resolution**2

    def footprint_cells(self, start_index: int = 0) -> int:
        return int(self.footprint(start_index).sum())


def dilate8(mask: np.ndarray) -> np.ndarray:
    """Boolean dilation with the 3x3 square (8-neighbourhood)."""
    out = mask.copy()
    out[1:, :] |= mask[:-1, :]
    out[:-1, :] |= mask[1:, :]
    grown = out.copy()
    out[:, 1:] |= grown[:, :-1]
    out[:, :-1] |= grown[:, 1:]
    return out


def dilate4(mask: np.ndarray) -> np.ndarray:
    out = mask.copy()
    out[1:, :] |= mask[:-1, :]
    out[:-1, :] |= mask[1:, :]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    return out


def flood_fill(free: np.ndarray, seed: tuple[int, int]) -> np.ndarray:
    """Cells of ``free`` 4-connected to ``seed`` = (ix, iy), by repeated dilation."""
    ix, iy = seed
    reach = np.zeros_like(free, dtype=bool)
    if not (0 <= iy < free.shape[0] and 0 <= ix < free.shape[1]) or not free[iy, ix]:
        return reach
    reach[iy, ix] = True
    # Dilate by several steps per check: the front moves one cell per dilation.
    while True:
        before = int(reach.sum())
        for _ in range(8):
            reach = dilate4(reach) & free
        if int(reach.sum()) == before:
            return reach


def clearance_cells(free: np.ndarray, max_cells: int = 40) -> np.ndarray:
    """Per free cell, how many 8-erosions it survives (a cheap clearance in cells)."""
    depth = np.zeros(free.shape, dtype=np.int32)
    current = free.copy()
    for k in range(1, max_cells + 1):
        current = current & ~dilate8(~current)
        if not current.any():
            break
        depth[current] = k
    return depth


AUTO_STARTS = 4  # starts derived for a map that declares none (as the built-in worlds have)
AUTO_CLEARANCE_M = 0.6  # the derived starts after the first keep this far from walls


def _auto_start(cells: np.ndarray, resolution: float, origin: tuple[float, float]) -> np.ndarray:
    """A start for worlds that declare none: the free cell farthest from walls
    (and from the grid's edge: a map whose outside is drawn free would
    otherwise start in a corner of the image)."""
    depth = clearance_cells(np.pad(cells == FREE, 1))[1:-1, 1:-1]
    if depth.max() == 0 and not (cells == FREE).any():
        raise WorldError("the map has no free cells")
    iy, ix = np.unravel_index(int(np.argmax(depth)), depth.shape)
    return np.array(
        [[origin[0] + (ix + 0.5) * resolution, origin[1] + (iy + 0.5) * resolution, 0.0]]
    )


def spread_starts(world: World, count: int = AUTO_STARTS) -> np.ndarray:
    """``world``'s first start, then up to ``count - 1`` more by farthest-point
    sampling: each the cell centre farthest (straight line) from every start
    so far among the free cells reachable from the first that keep
    :data:`AUTO_CLEARANCE_M` from every non-free cell; heading 0. The rule
    that gave the shipped real maps their starts. Fewer when fewer cells
    qualify."""
    from curiosity_mapper.common.planning import wall_distance  # numba: not for every import

    res, (ox, oy) = world.resolution, world.origin
    clear = wall_distance(world.solid, res, int(math.ceil(AUTO_CLEARANCE_M / res)) + 1)
    ys, xs = np.nonzero(world.reachable(0) & (clear >= AUTO_CLEARANCE_M))
    points = np.stack([ox + (xs + 0.5) * res, oy + (ys + 0.5) * res], 1)
    starts = [world.starts[0]]
    if len(points) == 0:
        return np.array(starts)
    gap = np.hypot(*(points - starts[0][:2]).T)
    while len(starts) < count and gap.max() > 0:
        i = int(np.argmax(gap))
        starts.append(np.array([points[i, 0], points[i, 1], 0.0]))
        gap = np.minimum(gap, np.hypot(*(points - points[i]).T))
    return np.array(starts)


def validate_starts(world: World) -> None:
    """Every start in a free cell, all in the area reachable from the first one."""
    reach = None
    for i, (x, y, th) in enumerate(world.starts):
        if not all(math.isfinite(v) for v in (x, y, th)):
            raise WorldError(f"{world.name}: start {i} has a non-finite value {[x, y, th]}")
        ix, iy = world.cell_of(x, y)
        if not world.inside(ix, iy):
            raise WorldError(
                f"{world.name}: start {i} ({x:.2f}, {y:.2f}) lies outside the map "
                f"(extent {tuple(round(v, 2) for v in world.extent)})"
            )
        if world.cells[iy, ix] != FREE:
            kind = "a wall" if world.cells[iy, ix] == OCCUPIED else "unknown space"
            raise WorldError(f"{world.name}: start {i} ({x:.2f}, {y:.2f}) is inside {kind}")
        if reach is None:
            reach = world.reachable(0)
        elif not reach[iy, ix]:
            raise WorldError(
                f"{world.name}: start {i} ({x:.2f}, {y:.2f}) cannot be reached from start 0"
            )


_REQUIRED = {
    "image": str,
    "resolution": (int, float),
    "origin": list,
    "occupied_thresh": (int, float),
    "free_thresh": (int, float),
    "negate": (int, bool),
}


def load_world(path: str | Path) -> World:
    """Load a map_server YAML (plus its image) into a :class:`World`."""
    path = Path(path)
    if not path.is_file():
        raise WorldError(f"world file not found: {path}")
    meta = _read_meta(path)
    res, origin = float(meta["resolution"]), meta["origin"]
    cells = _read_cells(path, meta)
    world = World(
        name=meta.get("name", path.stem),
        cells=cells,
        resolution=res,
        origin=(float(origin[0]), float(origin[1])),
        starts=_read_starts(path, meta, cells),
    )
    if meta.get("starts") is None:  # a plain map_server map: spread AUTO_STARTS over its floor
        world.starts = spread_starts(world)
    validate_starts(world)
    return world


def _read_meta(path: Path) -> dict:
    """The YAML's keys, each checked: a message that names the one that is wrong."""
    try:
        meta = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise WorldError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(meta, dict):
        raise WorldError(f"{path}: expected a YAML mapping with map_server keys, got {meta!r:.60}")
    for key, kind in _REQUIRED.items():
        if key not in meta:
            raise WorldError(
                f"{path}: missing key '{key}' (map_server YAML needs {list(_REQUIRED)})"
            )
        if not isinstance(meta[key], kind):
            raise WorldError(f"{path}: key '{key}' has the wrong type ({meta[key]!r})")
    res = float(meta["resolution"])
    if not (res > 0 and math.isfinite(res)):
        raise WorldError(f"{path}: resolution must be a positive number, got {res}")
    origin = meta["origin"]
    if len(origin) not in (2, 3) or not all(isinstance(v, (int, float)) for v in origin):
        raise WorldError(f"{path}: origin must be [x, y, yaw], got {origin}")
    if len(origin) == 3 and abs(float(origin[2])) > 1e-9:
        raise WorldError(f"{path}: rotated map origins (yaw != 0) are not supported")
    occ_t, free_t = float(meta["occupied_thresh"]), float(meta["free_thresh"])
    if not (0.0 <= free_t < occ_t <= 1.0):
        raise WorldError(
            f"{path}: need 0 <= free_thresh < occupied_thresh <= 1, got {free_t}, {occ_t}"
        )
    mode = meta.get("mode", "trinary")
    if mode not in ("trinary", "scale"):
        raise WorldError(f"{path}: unsupported mode '{mode}' (trinary or scale)")
    return meta


def _read_cells(path: Path, meta: dict) -> np.ndarray:
    """The image, thresholded into FREE / OCCUPIED / UNKNOWN cells, row 0 at the bottom."""
    image_path = (path.parent / meta["image"]).resolve()
    if not image_path.is_file():
        raise WorldError(f"{path}: image file not found: {image_path}")
    try:
        with Image.open(image_path) as img:
            img.load()
            pixels = np.asarray(img.convert("L") if img.mode not in ("L", "LA") else img)
    except (UnidentifiedImageError, OSError) as exc:
        raise WorldError(
            f"{path}: image {image_path.name} is not a readable PGM/PNG ({exc})"
        ) from exc
    if pixels.ndim == 3:  # LA: drop alpha
        pixels = pixels[..., 0]
    if pixels.ndim != 2 or min(pixels.shape) < 3:
        raise WorldError(f"{path}: image {image_path.name} has unusable shape {pixels.shape}")
    value = pixels.astype(np.float64) / 255.0
    p_occ = value if meta["negate"] else 1.0 - value
    cells = np.full(pixels.shape, UNKNOWN, dtype=np.int8)
    cells[p_occ > float(meta["occupied_thresh"])] = OCCUPIED
    cells[p_occ < float(meta["free_thresh"])] = FREE
    return np.flipud(cells).copy()  # image top row is the map's top


def _read_starts(path: Path, meta: dict, cells: np.ndarray) -> np.ndarray:
    """The YAML's ``starts``; without any, the free cell farthest from walls
    (:func:`load_world` then adds more, :func:`spread_starts`)."""
    starts = meta.get("starts")
    if starts is None:
        origin = meta["origin"]
        return _auto_start(cells, float(meta["resolution"]), (origin[0], origin[1]))
    try:
        starts_arr = np.asarray(starts, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise WorldError(f"{path}: starts must be a list of [x, y, theta]") from exc
    if starts_arr.ndim != 2 or starts_arr.shape[1] != 3 or len(starts_arr) == 0:
        raise WorldError(f"{path}: starts must be a non-empty list of [x, y, theta], got {starts}")
    return starts_arr


def save_world(world: World, yaml_path: str | Path) -> Path:
    """Write ``world`` as map_server YAML + PGM (trinary, negate 0) beside it."""
    yaml_path = Path(yaml_path)
    yaml_path.parent.mkdir(parents=True, exist_ok=True)
    pgm_path = yaml_path.with_suffix(".pgm")
    img = np.full(world.cells.shape, 205, dtype=np.uint8)  # map_saver's unknown grey
    img[world.cells == FREE] = 254
    img[world.cells == OCCUPIED] = 0
    Image.fromarray(np.flipud(img)).save(pgm_path)
    meta = {
        "name": world.name,
        "image": pgm_path.name,
        "resolution": world.resolution,
        "origin": [world.origin[0], world.origin[1], 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    if len(world.starts):
        meta["starts"] = [[round(float(v), 4) for v in s] for s in world.starts]
    yaml_path.write_text(yaml.safe_dump(meta, sort_keys=False))
    return yaml_path
