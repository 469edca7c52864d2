"""Pictures of a run: world, robot map, trajectories, novelty buffer.

:func:`render_rgb` is a fast numpy raster (Gymnasium's ``rgb_array``);
:func:`save_png` draws the same with matplotlib, with a legend and scale, for
people reading a report; :func:`save_world_png` a world with its starts;
:func:`save_counts_png` a SLAM map from its counts alone (the monitor's).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from curiosity_mapper.common.occupancy import OccupancyGrid, aligned_masks
from curiosity_mapper.common.world import World

WALL = np.array([60, 60, 60], np.uint8)
FLOOR = np.array([235, 235, 235], np.uint8)
MAP_FREE = np.array([170, 215, 255], np.uint8)
MAP_OCC = np.array([20, 60, 160], np.uint8)


def _pixels(world: World, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ix = np.floor((xy[:, 0] - world.origin[0]) / world.resolution).astype(int)
    iy = np.floor((xy[:, 1] - world.origin[1]) / world.resolution).astype(int)
    keep = (ix >= 0) & (iy >= 0) & (ix < world.shape[1]) & (iy < world.shape[0])
    return ix[keep], iy[keep]


def _base(world: World, grid: OccupancyGrid | None) -> np.ndarray:
    """World in grey; the map's known cells light blue, its walls dark blue."""
    img = np.where(world.solid[..., None].astype(bool), WALL, FLOOR).astype(np.uint8)
    if grid is not None:
        known, occupied = aligned_masks(world, grid)
        img[known] = MAP_FREE
        img[occupied] = MAP_OCC
    return img


def render_rgb(
    world: World,
    grid: OccupancyGrid | None,
    trajectory: np.ndarray,
    pose: np.ndarray,
    novelty: np.ndarray | None = None,
    scale: int = 2,
) -> np.ndarray:
    """(H*scale, W*scale, 3) uint8 image, north up."""
    img = _base(world, grid)
    if len(trajectory):
        ix, iy = _pixels(world, np.asarray(trajectory)[:, :2])
        img[iy, ix] = (220, 40, 40)
    if novelty is not None and len(novelty):
        ix, iy = _pixels(world, np.asarray(novelty))
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                jx = np.clip(ix + dx, 0, world.shape[1] - 1)
                jy = np.clip(iy + dy, 0, world.shape[0] - 1)
                img[jy, jx] = (30, 160, 60)
    ix, iy = _pixels(world, np.asarray(pose)[None, :2])
    for dx in range(-2, 3):
        for dy in range(-2, 3):
            img[
                np.clip(iy + dy, 0, world.shape[0] - 1), np.clip(ix + dx, 0, world.shape[1] - 1)
            ] = (
                250,
                140,
                0,
            )
    img = np.flipud(img)
    return np.ascontiguousarray(img.repeat(scale, axis=0).repeat(scale, axis=1))


def _figure(extent: tuple[float, float, float, float], width: float = 7.0, dpi: int = 110):
    """A matplotlib figure (Agg: no display needed) sized to the map's aspect."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xmin, xmax, ymin, ymax = extent
    height = width * (ymax - ymin) / max(xmax - xmin, 1e-9) + 0.6
    return plt.subplots(figsize=(width, height), dpi=dpi)


def _finish(fig, ax, path: str | Path, title: str) -> Path:
    """Axes labels, title, legend (if anything is labelled), saved and closed."""
    import matplotlib.pyplot as plt

    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def save_png(
    path: str | Path,
    world: World,
    grid: OccupancyGrid | None = None,
    trajectory: np.ndarray | None = None,
    estimate: np.ndarray | None = None,
    novelty: np.ndarray | None = None,
    novelty_k: float | None = None,
    title: str = "",
) -> Path:
    """World in grey, the robot's map in blue, trajectories and novelty circles."""
    from matplotlib.patches import Circle

    xmin, xmax, ymin, ymax = world.extent
    fig, ax = _figure(world.extent)
    ax.imshow(_base(world, grid), origin="lower", extent=world.extent, interpolation="nearest")
    if trajectory is not None and len(trajectory):
        t = np.asarray(trajectory)
        ax.plot(t[:, 0], t[:, 1], color="#d62728", lw=1.4, label="true path")
        ax.plot(*t[0, :2], "o", color="#d62728", ms=6)
        ax.plot(*t[-1, :2], "s", color="#d62728", ms=6)
    if estimate is not None and len(estimate):
        e = np.asarray(estimate)
        ax.plot(e[:, 0], e[:, 1], color="#ff7f0e", lw=1.0, ls="--", label="estimated path")
    if novelty is not None and len(novelty):
        n = np.asarray(novelty)
        ax.plot(n[:, 0], n[:, 1], "^", color="#2ca02c", ms=6, label="novelty buffer")
        if novelty_k:
            for p in n:
                ax.add_patch(Circle(p, novelty_k, fill=False, color="#2ca02c", lw=0.6, alpha=0.6))
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    return _finish(fig, ax, path, title or world.name)


def save_world_png(path: str | Path, world: World) -> Path:
    """The world with its numbered starts and their headings."""
    fig, ax = _figure(world.extent, width=6.0, dpi=100)
    ax.imshow(_base(world, None), origin="lower", extent=world.extent, interpolation="nearest")
    for i, (x, y, th) in enumerate(world.starts):
        ax.annotate(
            "",
            (x + 0.5 * np.cos(th), y + 0.5 * np.sin(th)),
            (x, y),
            arrowprops={"arrowstyle": "->", "color": "#d62728", "lw": 1.5},
        )
        ax.plot(x, y, "o", color="#d62728")
        ax.text(x + 0.15, y + 0.15, str(i), color="#d62728", fontsize=11, weight="bold")
    title = f"{world.name}: {world.floor_area():.1f} m2 of floor, starts 0-{len(world.starts) - 1}"
    return _finish(fig, ax, path, title)


def save_counts_png(
    path: str | Path,
    hits: np.ndarray,
    visits: np.ndarray,
    resolution: float,
    origin,
    occupied_threshold: float,
    pose: np.ndarray,
    trajectory: np.ndarray | None = None,
    title: str = "",
) -> Path:
    """A map from its hit and visit counts alone (a SLAM map without its
    world): unknown grey, free white, occupied black, the path and the pose."""
    occ = np.where(visits > 0, hits / np.maximum(visits, 1), np.nan)
    img = np.full((*hits.shape, 3), 205, np.uint8)
    img[visits > 0] = 255
    img[occ > occupied_threshold] = 30
    ox, oy = origin
    extent = (ox, ox + hits.shape[1] * resolution, oy, oy + hits.shape[0] * resolution)
    fig, ax = _figure(extent, dpi=100)
    ax.imshow(img, origin="lower", extent=extent)
    if trajectory is not None and len(trajectory):
        ax.plot(
            trajectory[:, 0], trajectory[:, 1], color="#ff7f0e", lw=1.2, label="SLAM trajectory"
        )
    ax.plot(pose[0], pose[1], "o", color="#d62728", label="now")
    ax.arrow(
        pose[0], pose[1], 0.4 * np.cos(pose[2]), 0.4 * np.sin(pose[2]), width=0.03, color="#d62728"
    )
    return _finish(fig, ax, path, title)
