"""``bench env``: simulator and known-pose mapping throughput on one core."""

from __future__ import annotations

import time

import numpy as np

from curiosity_mapper.common.catalog import resolve_world
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.common.sim import SimConfig, Simulator


def _drive(sim: Simulator, world, steps: int, grid: OccupancyGrid | None, seed: int) -> float:
    """Steps/s of a forward-biased random walk; crashes restart at the next start."""
    rng = np.random.default_rng(seed)
    actions = np.stack([rng.uniform(0.5, 1.0, steps), rng.uniform(-1, 1, steps)], axis=1)
    lidar = sim.cfg.lidar
    start = 0
    sim.reset(world.starts[start], np.random.default_rng(seed))
    t0 = time.perf_counter()
    for i in range(steps):
        sim.step(actions[i])
        if grid is not None:
            grid.integrate(sim.pose, sim.ranges, sim.offsets, lidar.max_range, lidar.max_range)
        if sim.ranges.min() <= 0.2:
            start = (start + 1) % len(world.starts)
            sim.reset(world.starts[start], sim.rng)
            if grid is not None:
                grid.reset()
    return steps / (time.perf_counter() - t0)


def bench_env(world_name: str = "env1", steps: int = 50_000, seed: int = 0) -> dict:
    world = resolve_world(world_name)
    cfg = SimConfig()
    sim = Simulator(world, cfg)
    grid = OccupancyGrid.for_world(world)
    _drive(sim, world, 200, grid, seed)  # compile and warm caches
    sim_rate = _drive(sim, world, steps, None, seed)
    map_rate = _drive(sim, world, steps, grid, seed)

    import curiosity_mapper.actors  # noqa: F401  (registers the env)
    from curiosity_mapper.actors.env import ApartmentExploreEnv
    from curiosity_mapper.actors.policies import WanderPolicy

    env = ApartmentExploreEnv(world=world_name)
    policy = WanderPolicy(cfg.lidar.beams, seed)
    obs, _ = env.reset(seed=seed)
    n_env = max(steps // 5, 1000)
    t0 = time.perf_counter()
    for _ in range(n_env):
        obs, _, term, trunc, _ = env.step(policy(obs))
        if term or trunc:
            obs, _ = env.reset()
    env_rate = n_env / (time.perf_counter() - t0)
    return {
        "world": world.name,
        "beams": cfg.lidar.beams,
        "steps": steps,
        "steps_per_s": round(sim_rate, 1),
        "steps_per_s_mapping": round(map_rate, 1),
        "gym_steps_per_s": round(env_rate, 1),
        "rays_per_s": round(sim_rate * cfg.lidar.beams, 1),
    }
