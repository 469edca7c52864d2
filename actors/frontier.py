"""The project's first frontier baseline, by its old names: explore_lite's
rule, now :mod:`curiosity_mapper.actors.planners.explore_lite` (the shared
machinery is :mod:`curiosity_mapper.actors.planners.base`).

:func:`explorer_for` is the training guide's explorer: explore_lite's rule
with its default parameters (not the tuned ones frozen in
``configs/planners/explore-lite.toml``), so that tuning the evaluation's
opponents never changes how training is guided.
"""

from __future__ import annotations

from curiosity_mapper.actors.planners import planner_digest
from curiosity_mapper.actors.planners.base import (
    ESCAPE_COST,
    TURN_IN_PLACE,
    Frontier,
    frontier_cells,
    label_frontiers,
    label_frontiers_reference,
)
from curiosity_mapper.actors.planners.explore_lite import ExploreLite as FrontierExplorer
from curiosity_mapper.actors.planners.explore_lite import ExploreLiteConfig as FrontierConfig


def behaviour_digest() -> str:
    """A digest of the code the explorer's behaviour depends on: evaluations
    cached for the baseline are valid while it is unchanged."""
    return planner_digest("explore-lite")


def explorer_for(env) -> FrontierExplorer:
    """explore_lite's rule with its defaults on ``env``'s SLAM map, with the
    robot's speed limits and radius (the training guide's explorer)."""
    robot = env.cfg.sim.robot
    cfg = FrontierConfig(v_max=robot.v_max, w_max=robot.w_max, robot_radius=robot.radius)
    return FrontierExplorer(env.pose_source.map, cfg, env.cfg.sim.lidar.beams)


__all__ = [
    "ESCAPE_COST",
    "TURN_IN_PLACE",
    "Frontier",
    "FrontierConfig",
    "FrontierExplorer",
    "behaviour_digest",
    "explorer_for",
    "frontier_cells",
    "label_frontiers",
    "label_frontiers_reference",
]
