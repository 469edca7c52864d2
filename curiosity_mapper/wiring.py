"""Where the roles meet: pose sources and envs built from their names.

The actors role knows only the :class:`PoseSource` interface; which one an
env or an actor process gets (known poses, the RBPF in this process, the SLAM
service over Zenoh) is decided here, the one place that imports both the
actors and the SLAM service.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import gymnasium
import numpy as np

from curiosity_mapper import ENV_ID as ENV_ID  # re-exported: the Gymnasium id
from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.interfaces import PoseSource
from curiosity_mapper.common.sim import Simulator

IN_PROCESS = ("truth", "rbpf")


def in_process_pose_source(kind: str) -> Callable[[Simulator], PoseSource] | None:
    """A factory for the env's pose source; None: the env's own known-pose mapping."""
    if kind == "truth":
        return None
    if kind == "rbpf":
        from curiosity_mapper.slam_service.local import RbpfPoseSource

        return lambda _sim: RbpfPoseSource()
    raise ConfigError(f"unknown pose source '{kind}' (in-process ones: {', '.join(IN_PROCESS)})")


def make_env(
    cfg: EnvConfig | None = None,
    render_mode: str | None = None,
    symmetric_actions: bool = False,
    **overrides,
) -> gymnasium.Env:
    """An env whose ``pose_source`` name (truth or rbpf) is wired in; also the
    Gymnasium entry point of :data:`ENV_ID`.

    The env's action is the policy's raw outputs, forward speed in [0, 1] and
    turn rate in [-1, 1]. ``symmetric_actions=True`` wraps it in a [-1, 1] box
    for both (speed = (a + 1) / 2), the box Stable-Baselines3 expects.
    """
    cfg = replace(cfg or EnvConfig(), **overrides)
    source = in_process_pose_source(cfg.pose_source)
    env = ApartmentExploreEnv(cfg, render_mode=render_mode, pose_source=source)
    if not symmetric_actions:
        return env
    # float32 bounds: float64 ones make Gymnasium warn that it lowered their precision.
    return gymnasium.wrappers.RescaleAction(
        env, np.full(2, -1.0, np.float32), np.ones(2, np.float32)
    )


def remote_pose_source(session, namespace: str, client_id: str, service: str = ""):
    """The SLAM service's client as a pose source (over an open Zenoh session)."""
    from curiosity_mapper.slam_service.client import RemoteSlamPoseSource

    return RemoteSlamPoseSource(
        session, namespace, client_id, service or None, discover_timeout=120.0
    )


def actor_pose_source(session, namespace: str, cfg):
    """The actor process's pose source for ``cfg.slam`` (an ``ActorConfig``):
    the SLAM service's client, or an in-process factory for the env."""
    if cfg.slam == "remote":
        return remote_pose_source(session, namespace, cfg.actor_id, cfg.slam_service)
    return in_process_pose_source(cfg.slam)
