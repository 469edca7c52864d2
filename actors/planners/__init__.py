"""Classical frontier planners on the learned policies' protocol.

Each planner is one file: a :class:`~.base.PlannerConfig` subclass with its
parameters and a :class:`~.base.FrontierPlanner` subclass that scores the
candidate frontiers; this module is the only place that names them all.
Their tuned parameters are frozen in ``configs/planners/<name>.toml`` (chosen
on ``flat:validation`` by ``experiments/tune_planners.py``), so that the
learned explorer is measured against fixed opponents.

    planner = make_planner("nearest", env)   # a policy: reset(), planner(obs), finished
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

from curiosity_mapper.actors.planners.base import FrontierPlanner, PlannerConfig
from curiosity_mapper.actors.planners.distance_advantage import DistanceAdvantage
from curiosity_mapper.actors.planners.explore_lite import ExploreLite
from curiosity_mapper.actors.planners.info_gain import InfoGain
from curiosity_mapper.actors.planners.nearest import Nearest
from curiosity_mapper.actors.planners.tsp import Tsp
from curiosity_mapper.common.config import from_dict, read_toml
from curiosity_mapper.common.errors import ConfigError

PLANNERS: dict[str, type[FrontierPlanner]] = {
    "nearest": Nearest,
    "explore-lite": ExploreLite,
    "distance-advantage": DistanceAdvantage,
    "info-gain": InfoGain,
    "tsp": Tsp,
}
ALIASES = {"frontier": "explore-lite"}  # the project's first baseline, by its old name
# configs/planners/ in a checkout (actors/planners/../../configs) and in the
# installed package (curiosity_mapper/actors/planners/../../configs) alike
FROZEN_DIR = Path(__file__).resolve().parents[2] / "configs" / "planners"


def planner_names() -> list[str]:
    """The planners' names (aliases not included)."""
    return list(PLANNERS)


def canonical_name(name: str) -> str:
    """``name`` with its alias resolved; :class:`ConfigError` listing the names
    there are when it is none of them."""
    name = ALIASES.get(name, name)
    if name not in PLANNERS:
        known = ", ".join([*PLANNERS, *ALIASES])
        raise ConfigError(f"unknown planner {name!r} (there are: {known})")
    return name


def frozen_path(name: str) -> Path:
    return FROZEN_DIR / f"{canonical_name(name)}.toml"


def planner_config(name: str, **overrides) -> PlannerConfig:
    """The planner's config: its defaults, then its frozen tuned parameters
    (when the file is there), then ``overrides``."""
    name = canonical_name(name)
    cls = PLANNERS[name].Config
    path = frozen_path(name)
    frozen = read_toml(path) if path.is_file() else {}
    return from_dict(cls, {**frozen, **overrides})


def make_planner(name: str, env, **overrides) -> FrontierPlanner:
    """Planner ``name`` on ``env``'s SLAM map, with the robot's speed limits and
    radius (and the LiDAR's range where the planner casts rays)."""
    robot, lidar = env.cfg.sim.robot, env.cfg.sim.lidar
    fields = {f.name for f in dataclasses.fields(PLANNERS[canonical_name(name)].Config)}
    body = {"v_max": robot.v_max, "w_max": robot.w_max, "robot_radius": robot.radius}
    if "scan_range" in fields:
        body["scan_range"] = lidar.max_range
    cfg = planner_config(name, **{**body, **overrides})
    return PLANNERS[canonical_name(name)](env.pose_source.map, cfg, lidar.beams)


def planner_digest(name: str) -> str:
    """A digest of what planner ``name`` does: the planner package's code, the
    path planner and follower (common/planning.py) and its frozen config;
    results cached for it hold while the digest is unchanged."""
    from curiosity_mapper.common import planning

    digest = hashlib.sha256(canonical_name(name).encode())
    for path in [*sorted(Path(__file__).parent.glob("*.py")), Path(planning.__file__)]:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    frozen = frozen_path(name)
    if frozen.is_file():
        digest.update(frozen.read_bytes())
    return digest.hexdigest()[:16]


__all__ = [
    "ALIASES",
    "FROZEN_DIR",
    "PLANNERS",
    "FrontierPlanner",
    "PlannerConfig",
    "canonical_name",
    "make_planner",
    "planner_config",
    "planner_digest",
    "planner_names",
]
