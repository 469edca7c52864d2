"""The learned explorer: the classical planners' frontier machinery
(:mod:`.chooser`), with a learned model of which frontiers open onto unseen
floor (:mod:`.region`) deciding the order they are visited in; its file
(:mod:`.scorer`).

    chooser = make_chooser(env, LinearScorer(weights))   # a policy, like a planner
    chooser = explorer_policy("explorer.pt", env)        # from an explorer file
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

from curiosity_mapper.actors.explorer.chooser import (
    FEATURES,
    Chooser,
    ChooserConfig,
    LinearScorer,
    candidate_features,
    info_gain_weights,
)
from curiosity_mapper.actors.explorer.region import RegionNet, RegionRule
from curiosity_mapper.actors.explorer.scorer import (
    is_explorer_file,
    load_explorer,
    save_explorer,
)
from curiosity_mapper.actors.planners import planner_config, planner_digest
from curiosity_mapper.actors.safety import CollisionMonitor
from curiosity_mapper.common.config import from_dict
from curiosity_mapper.common.raycast import beam_offsets


def make_chooser(env, scorer, **overrides) -> Chooser:
    """A :class:`~.chooser.Chooser` on ``env``'s SLAM map: the shared frontier
    settings of info-gain's frozen configuration (the rule it starts from),
    the robot's limits and the LiDAR's range, then ``overrides``."""
    ig = planner_config("info-gain")
    shared = [f.name for f in dataclasses.fields(ChooserConfig) if hasattr(ig, f.name)]
    body = {name: getattr(ig, name) for name in shared}
    robot, lidar = env.cfg.sim.robot, env.cfg.sim.lidar
    body.update(
        v_max=robot.v_max, w_max=robot.w_max, robot_radius=robot.radius, scan_range=lidar.max_range
    )
    cfg = from_dict(ChooserConfig, {**body, **overrides})
    monitor = None
    if cfg.safety_keep > 0:
        offsets = beam_offsets(lidar.beams)  # the scan the policy is given
        monitor = CollisionMonitor(offsets, robot, lidar.max_range, cfg.safety_keep, steer=True)
    return Chooser(env.pose_source.map, cfg, lidar.beams, scorer, monitor)


# the robot's and the LiDAR's: from the env it drives, not from the file
ROBOT_FIELDS = ("v_max", "w_max", "robot_radius", "scan_range")


def explorer_policy(path: str | Path, env) -> Chooser:
    """The chooser an explorer file describes, on ``env``: its scorer and its
    frontier settings, with the env's robot limits and LiDAR range."""
    rule, meta = load_explorer(path)
    settings = {k: v for k, v in meta["chooser"].items() if k not in ROBOT_FIELDS}
    return make_chooser(env, rule, **settings)


def explorer_digest(path: str | Path) -> str:
    """What an explorer file's behaviour depends on: its bytes, this package's
    code and the planners' (with info-gain's frozen settings, which the chooser
    starts from); results cached for it hold while the digest is unchanged."""
    digest = hashlib.sha256(Path(path).read_bytes())
    for code in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(code.name.encode())
        digest.update(code.read_bytes())
    digest.update(planner_digest("info-gain").encode())
    return digest.hexdigest()[:16]


__all__ = [
    "FEATURES",
    "Chooser",
    "ChooserConfig",
    "LinearScorer",
    "RegionNet",
    "RegionRule",
    "candidate_features",
    "explorer_digest",
    "explorer_policy",
    "info_gain_weights",
    "is_explorer_file",
    "load_explorer",
    "make_chooser",
    "save_explorer",
]
