"""Guided exploration: a frontier explorer drives while the policy is stuck.

Without it, the env1 runs all ended the same way: the learned route reaches its last room
(bedroom 2 or bedroom 1 of env1) by action ~55 and the robot circles there for
the remaining ~445 actions. The critic is right about that state (n-step
returns made Q ~0 where nothing more is paid); what is missing is experience of
the way out: from the last room back down the hallway and through the other
bedroom's door is ~40 actions of nothing paid and two door passages, and no
exploration noise on the actions or on the weights produces it often enough to
be learned (an offline noise study: 0.76-0.82 mean completeness from the
stuck route whatever the noise).

DDPG is off-policy, so the experience can come from any behaviour. While the
policy is stuck (the map grew less than ``min_gain`` over the last ``patience``
actions) this module hands the wheels to the frontier explorer of
:mod:`actors.frontier` (on the same SLAM map and pose, in the same action
space) until the map grew by ``handback_gain`` or ``duration`` actions passed,
then gives them back. The transitions are sent as any others: the learner sees
what the exploration found, with its curiosity rewards, and the policy learns
to take that way itself (DDPG from demonstrations, Vecerik et al. 2017, and
Nair et al. 2018 use a teacher's transitions the same way).

The guide is only for training and fades out: it is armed in an episode with
a probability falling linearly from ``probability`` at policy version 0 to 0 at
``until_version`` (the version of the weights the episode starts with: the
learner's clock, so the schedule is the same for any number of actors and
carries on where a resumed run left off); later episodes are the policy's
alone, and evaluation never uses it. Every episode reports how many of its
actions the guide chose, so the curve says which episodes were the policy's.
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass

import numpy as np

from curiosity_mapper.actors.frontier import explorer_for
from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.interfaces import PoseSourceLost

log = logging.getLogger("guide")
GUIDE_KINDS = ("none", "frontier")


@dataclass
class GuideConfig:
    """Training-time guided exploration (not in the paper; on by default)."""

    kind: str = param(
        "frontier",
        "frontier: a frontier explorer drives while the policy is stuck (none: off)",
        choices=list(GUIDE_KINDS),
    )
    until_version: int = param(
        400, "guidance fades out linearly over the policy versions up to this one (then off)"
    )
    probability: float = param(1.0, "chance that the guide is armed at policy version 0")
    patience: int = param(30, "stuck: the map grew less than min_gain over this many actions")
    min_gain: float = param(0.01, "stuck: completeness gain below this over `patience` actions")
    handback_gain: float = param(0.1, "the guide hands back once the map grew by this much")
    duration: int = param(100, "the guide hands back after this many actions at the latest")

    def __post_init__(self) -> None:
        if self.kind not in GUIDE_KINDS:
            raise ConfigError(
                f"guide: kind must be one of {', '.join(GUIDE_KINDS)}, got {self.kind!r}"
            )
        if self.until_version < 0 or not 0.0 <= self.probability <= 1.0:
            raise ConfigError("guide: need until_version >= 0 and 0 <= probability <= 1")
        if self.patience < 1 or self.duration < 1:
            raise ConfigError("guide: need patience >= 1 and duration >= 1")
        if self.min_gain < 0 or self.handback_gain <= 0:
            raise ConfigError("guide: need min_gain >= 0 and handback_gain > 0")


class Guide:
    """Decides, step by step, whether the policy or the explorer acts.

    ``explorer`` is any policy with ``reset()`` and ``__call__(obs) -> action``
    and a ``finished`` flag (in training a
    :class:`~curiosity_mapper.actors.frontier.FrontierExplorer`)."""

    def __init__(self, cfg: GuideConfig, explorer, rng: np.random.Generator) -> None:
        self.cfg, self.explorer, self.rng = cfg, explorer, rng
        self.armed = False
        self.driving = False
        self.actions = 0  # guided actions in this episode
        self.handovers = 0  # hand-overs in this episode
        self.lost = 0  # episodes whose map went out of reach while the guide drove
        self._history: deque[float] = deque(maxlen=cfg.patience + 1)
        self._since = 0
        self._taken_at = 0.0

    def arm_probability(self, version: int) -> float:
        """P(armed) in an episode that starts with policy ``version``."""
        c = self.cfg
        if c.kind == "none" or version >= c.until_version:
            return 0.0
        return c.probability * (1.0 - max(version, 0) / c.until_version)

    def reset(self, completeness: float, version: int) -> bool:
        """A new episode begins with policy ``version``; returns whether the
        guide is armed in it."""
        p = self.arm_probability(version)
        self.armed = p > 0 and bool(self.rng.random() < p)
        self.driving, self.actions, self.handovers = False, 0, 0
        self._history.clear()
        self._history.append(completeness)
        return self.armed

    def act(self, obs: np.ndarray) -> np.ndarray | None:
        """The explorer's action while it drives, else None (the policy acts)."""
        if not self.driving:
            return None
        try:
            action = self.explorer(obs)
        except PoseSourceLost as exc:
            # The map it plans on is out of reach (a SLAM service cut off or
            # restarted: the netns fault test killed an actor this way). The
            # policy drives for the rest of the episode; the env's next pose
            # update ends the episode if the session itself is gone.
            log.warning("guide: %s; the policy drives until the next episode", exc)
            self.driving = self.armed = False
            self.lost += 1
            return None
        if self.explorer.finished:  # nothing left to explore: the policy's, for good
            self.driving = self.armed = False  # (no replanning on every later stall)
            return None
        self.actions += 1
        self._since += 1
        return np.asarray(action, np.float32)

    def observe(self, completeness: float) -> None:
        """After each step: the estimated completeness it reached."""
        self._history.append(completeness)
        if not self.armed:
            return
        c = self.cfg
        if self.driving:
            if completeness - self._taken_at >= c.handback_gain or self._since >= c.duration:
                self.driving = False
                self._history.clear()  # a fresh window for the policy
                self._history.append(completeness)
            return
        if len(self._history) > c.patience and completeness - self._history[0] < c.min_gain:
            self.driving, self._since, self._taken_at = True, 0, completeness
            self.handovers += 1
            self.explorer.reset()


def frontier_guide(cfg: GuideConfig, env, rng: np.random.Generator) -> Guide:
    """A guide whose explorer plans on ``env``'s SLAM map with the robot's limits."""
    return Guide(cfg, explorer_for(env), rng)
