"""The learned explorer: the classical planners' frontier machinery with the
choice among the candidates learned (:mod:`.chooser`).

    chooser = make_chooser(env, LinearScorer(weights))   # a policy, like a planner
"""

from __future__ import annotations

import dataclasses

from curiosity_mapper.actors.explorer.chooser import (
    FEATURES,
    Chooser,
    ChooserConfig,
    LinearScorer,
    candidate_features,
    info_gain_weights,
)
from curiosity_mapper.actors.planners import planner_config
from curiosity_mapper.common.config import from_dict


def make_chooser(env, scorer, on_choice=None, **overrides) -> Chooser:
    """A :class:`~.chooser.Chooser` on ``env``'s SLAM map: the shared frontier
    settings of info-gain's frozen configuration (the rule it starts from),
    the robot's limits and the LiDAR's range, then ``overrides``."""
    ig = planner_config("info-gain")
    body = {f.name: getattr(ig, f.name) for f in dataclasses.fields(ChooserConfig)}
    robot, lidar = env.cfg.sim.robot, env.cfg.sim.lidar
    body.update(
        v_max=robot.v_max, w_max=robot.w_max, robot_radius=robot.radius, scan_range=lidar.max_range
    )
    cfg = from_dict(ChooserConfig, {**body, **overrides})
    return Chooser(env.pose_source.map, cfg, lidar.beams, scorer, on_choice)


__all__ = [
    "FEATURES",
    "Chooser",
    "ChooserConfig",
    "LinearScorer",
    "candidate_features",
    "info_gain_weights",
    "make_chooser",
]
