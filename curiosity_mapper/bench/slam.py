"""``bench slam``: accuracy and speed of the RBPF on a scripted exploration.

The route visits the world's starts in turn along planned paths (pure pursuit
on the true pose: the route is scripted, the filter sees only odometry and
scans). The filter's ATE is compared with raw odometry's, its map's
completeness with a known-pose map's, on the same recorded run; speed is the
filter's processed updates per second on both cores and on one, and the round
trip of an update through a SLAM service process over Zenoh.
"""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

from curiosity_mapper.common.occupancy import OccupancyGrid, completeness_on
from curiosity_mapper.common.planning import (
    PathFollower,
    cost_to_go,
    extract_path,
    navigation_cost,
    wall_distance,
)
from curiosity_mapper.common.raycast import beam_offsets
from curiosity_mapper.common.sim import SimConfig, Simulator
from curiosity_mapper.common.world import World
from curiosity_mapper.slam_service.rbpf import RBPF, RbpfConfig, map_spec_for


@dataclass
class Route:
    truth: np.ndarray  # (T, 3)
    odom: np.ndarray  # (T, 3)
    ranges: np.ndarray  # (T, beams)


def record_route(world: World, cfg: SimConfig, seed: int = 0, max_steps: int = 600) -> Route:
    """Drive start 0 -> 1 -> 2 -> 3 along planned paths; record what the robot senses."""
    sim = Simulator(world, cfg)
    sim.reset(world.starts[0], np.random.default_rng(seed))
    clearance = wall_distance(world.solid, world.resolution, 16)
    cost = navigation_cost(clearance, cfg.robot.radius + 0.12, 0.6)
    follower = PathFollower(v_max=cfg.robot.v_max, w_max=cfg.robot.w_max)
    truth, odom, ranges = [sim.pose.copy()], [sim.odom.copy()], [sim.ranges.copy()]
    goals = list(range(1, len(world.starts))) or [0]
    for g in goals:
        gx, gy = world.cell_of(*world.starts[g][:2])
        dist = cost_to_go(cost, gy, gx)
        sx, sy = world.cell_of(*sim.pose[:2])
        cells = extract_path(dist, (sy, sx))
        if not cells:
            continue
        ox, oy, res = world.origin[0], world.origin[1], world.resolution
        follower.set_path([(ox + (c[1] + 0.5) * res, oy + (c[0] + 0.5) * res) for c in cells])
        while not follower.done(sim.pose) and len(truth) < max_steps:
            sim.step(follower(sim.pose))
            truth.append(sim.pose.copy())
            odom.append(sim.odom.copy())
            ranges.append(sim.ranges.copy())
    return Route(np.array(truth), np.array(odom), np.array(ranges))


def run_filter(world: World, route: Route, cfg: RbpfConfig, seed: int = 0):
    """(estimates, seconds per processed update, filter) over a recorded route."""
    f = RBPF(cfg, map_spec_for(world), seed=seed)
    f.start(route.truth[0], route.odom[0], route.ranges[0])
    estimates, times = [route.truth[0].copy()], []
    for t in range(1, len(route.truth)):
        u = f.update(route.odom[t], route.ranges[t])
        estimates.append(u.pose)
        if u.processed:
            times.append(u.seconds)
    return np.array(estimates), np.array(times), f


def ate(estimate: np.ndarray, truth: np.ndarray) -> float:
    """RMS position error, metres."""
    return float(np.sqrt(np.mean(np.sum((estimate[:, :2] - truth[:, :2]) ** 2, axis=1))))


def zenoh_round_trip(world: World, route: Route, updates: int = 100) -> dict:
    """Start a SLAM service process on loopback and time updates through it."""
    import zenoh  # noqa: F401  (fail early if missing)

    from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session
    from curiosity_mapper.slam_service.client import RemoteSlamPoseSource

    port = free_tcp_port()
    ns = f"bench{port}"
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "curiosity_mapper",
            "slam",
            "--listen",
            endpoint,
            "--namespace",
            ns,
            "--service-id",
            "bench",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        with open_session(ZenohOptions(connect=[endpoint], namespace=ns)) as session:
            source = RemoteSlamPoseSource(session, ns, "bench-actor", discover_timeout=60.0)
            source.reset(world, 0, route.truth[0], route.odom[0], route.ranges[0])
            source.client.round_trips.clear()
            server, t0 = [], time.perf_counter()
            n = min(updates, len(route.truth) - 1)
            for t in range(1, n + 1):
                est = source.update(route.odom[t], route.ranges[t])
                server.append(est.seconds)
            wall = time.perf_counter() - t0
            rtt = np.array(source.client.round_trips)
            source.close()
        overhead = rtt - np.array(server)
        return {
            "zenoh_rtt_ms_p50": round(1000 * float(np.median(rtt)), 3),
            "zenoh_rtt_ms_p99": round(1000 * float(np.percentile(rtt, 99)), 3),
            "zenoh_overhead_ms_p50": round(1000 * float(np.median(overhead)), 3),
            "zenoh_updates_per_s": round(n / wall, 1),
        }
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def save_picture(path: Path, world: World, route: Route, estimates: np.ndarray, grid) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from curiosity_mapper.common.occupancy import aligned_masks
    from curiosity_mapper.common.render import FLOOR, MAP_OCC, WALL

    xmin, xmax, ymin, ymax = world.extent
    fig, axes = plt.subplots(1, 2, figsize=(12, 6 * (ymax - ymin) / (xmax - xmin) + 0.8), dpi=100)
    truth_img = np.where(world.solid[..., None].astype(bool), WALL, FLOOR).astype(np.uint8)
    axes[0].imshow(truth_img, origin="lower", extent=(xmin, xmax, ymin, ymax))
    axes[0].set_title("ground truth, true and odometry paths")
    axes[0].plot(route.truth[:, 0], route.truth[:, 1], color="#d62728", lw=1.4, label="true")
    axes[0].plot(
        route.odom[:, 0], route.odom[:, 1], color="#7f7f7f", lw=1.0, ls=":", label="odometry"
    )
    gx0, gy0 = grid.origin
    gh, gw = grid.hits.shape
    extent = (gx0, gx0 + gw * grid.resolution, gy0, gy0 + gh * grid.resolution)
    img = np.full((gh, gw, 3), 205, np.uint8)
    img[grid.known()] = FLOOR
    img[grid.occupied()] = MAP_OCC
    axes[1].imshow(img, origin="lower", extent=extent)
    known, _ = aligned_masks(world, grid)
    axes[1].set_title("SLAM map (best particle), SLAM and true paths")
    axes[1].plot(route.truth[:, 0], route.truth[:, 1], color="#d62728", lw=1.4, label="true")
    axes[1].plot(estimates[:, 0], estimates[:, 1], color="#ff7f0e", lw=1.0, ls="--", label="SLAM")
    for ax in axes:
        ax.set_xlim(xmin, xmax)
        ax.set_ylim(ymin, ymax)
        ax.legend(loc="upper right", fontsize=8)
        ax.set_xlabel("x [m]")
    fig.suptitle(f"{world.name}: RBPF SLAM vs ground truth")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _speeds(values: list[float]) -> str:
    return f"best {max(values):.1f} of " + ", ".join(f"{v:.1f}" for v in values)


def bench_slam(
    world: World,
    particles: int = 80,
    seed: int = 0,
    out: Path | None = None,
    zenoh_updates: int = 100,
    repeats: int = 3,
    log=print,
) -> dict:
    sim_cfg = SimConfig()
    route = record_route(world, sim_cfg, seed)
    log(f"[bench slam] route of {len(route.truth)} steps on {world.name}")
    cfg = RbpfConfig(particles=particles)
    known = OccupancyGrid.for_world(world)
    offsets = beam_offsets(sim_cfg.lidar.beams)
    for t in range(len(route.truth)):
        known.integrate(route.truth[t], route.ranges[t], offsets, 10.0, 10.0)
    warm = Route(route.truth[:6], route.odom[:6], route.ranges[:6])
    run_filter(world, warm, cfg, seed)  # compile the kernels outside the timing
    threads = numba.get_num_threads()
    # Each speed is the best of ``repeats`` runs of the route (timeit's rule:
    # other tenants of a shared machine only ever add time); all are reported.
    speeds, speeds1 = [], []
    for _ in range(repeats):
        estimates, times, f = run_filter(world, route, cfg, seed)
        speeds.append(1 / times.mean())
    log(f"[bench slam] {threads} threads: {_speeds(speeds)} processed updates/s")
    numba.set_num_threads(1)
    try:
        for _ in range(repeats):
            speeds1.append(1 / run_filter(world, route, cfg, seed)[1].mean())
    finally:
        numba.set_num_threads(threads)
    log(f"[bench slam] 1 thread: {_speeds(speeds1)} processed updates/s")
    grid = f.best_map()
    result = {
        "world": world.name,
        "particles": particles,
        "beams": cfg.beams,
        "steps": int(len(route.truth)),
        "processed_updates": int(len(times)),
        "updates_per_s": round(float(max(speeds)), 1),
        "updates_per_s_1core": round(float(max(speeds1)), 1),
        "updates_per_s_runs": [round(float(v), 1) for v in speeds],
        "updates_per_s_1core_runs": [round(float(v), 1) for v in speeds1],
        "threads": threads,
        "ate_slam_m": round(ate(estimates, route.truth), 4),
        "ate_odom_m": round(ate(route.odom, route.truth), 4),
        "completeness_slam": round(completeness_on(world, grid), 4),
        "completeness_truth": round(known.completeness(), 4),
        "completeness_slam_estimate": round(f.completeness(), 4),
        "resamples": f.resamples,
    }
    result["ate_ratio"] = round(result["ate_slam_m"] / max(result["ate_odom_m"], 1e-9), 4)
    if zenoh_updates > 0:
        result.update(zenoh_round_trip(world, route, zenoh_updates))
    if out is not None:
        result["picture"] = str(save_picture(Path(out), world, route, estimates, grid))
    return result
