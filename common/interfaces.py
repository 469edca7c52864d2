"""The small interfaces the roles talk through.

Each has an in-process implementation (tests, evaluation) and, where a role
runs in its own process, one over Zenoh. Code that uses an interface never
knows which one it got.
"""

from __future__ import annotations

import abc
import threading
from dataclasses import dataclass

import numpy as np

from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.common.world import World


@dataclass
class PoseEstimate:
    """What the pose source believes after a scan."""

    pose: np.ndarray  # (3,) x, y, theta in the map frame
    completeness: float  # known map cells / footprint cells, as the source estimates it
    entropy: float  # map entropy, bits
    processed: bool  # whether this scan updated the map (SLAM gates on motion)
    neff: float = float("nan")  # effective sample size (particle filters)
    seconds: float = 0.0  # time the update took


class PoseSourceLost(RuntimeError):
    """The pose source's state is gone (e.g. its SLAM service died): this
    episode cannot go on; a new one (reset) may."""


class PoseSource(abc.ABC):
    """Where the env's pose estimate and map come from."""

    @abc.abstractmethod
    def reset(
        self,
        world: World,
        start_index: int,
        initial_pose: np.ndarray,
        odometry: np.ndarray,
        ranges: np.ndarray,
        seed: int | None = None,
    ) -> PoseEstimate:
        """Start a new episode at ``initial_pose`` (the map frame's origin pose)
        with the first odometry reading and scan. A SLAM source uses only the
        world's grid geometry and footprint size, never its cells. ``seed``
        fixes a stochastic source's noise for this episode alone (None: a
        stream of the source's own, which depends on the episodes before)."""

    @abc.abstractmethod
    def update(self, odometry: np.ndarray, ranges: np.ndarray) -> PoseEstimate:
        """Integrate one odometry reading (cumulative pose) and its scan."""

    @abc.abstractmethod
    def map(self) -> OccupancyGrid:
        """The current map (the best particle's, for a particle filter). It
        may be the source's live map, read-only: valid until the next update
        or reset, and copied by a reader that keeps it longer."""

    def particles(self) -> np.ndarray | None:
        """The filter's particle poses (N, 3), where this source has them here."""
        return None

    def close(self) -> None:
        """Release whatever the source holds (sessions, processes)."""


class Policy(abc.ABC):
    """Observation (Eq. 8) -> the two raw action outputs."""

    version: int = -1  # the weights version acting now

    @abc.abstractmethod
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action for one observation, shape (2,)."""


@dataclass
class SinkStats:
    """What a transition sink has done so far (the actor's status reports it)."""

    sends: int = 0  # deliveries tried, resends included
    resends: int = 0
    acked_batches: int = 0
    acked_transitions: int = 0
    rejected_batches: int = 0  # the learner refused them: logged, counted
    blocked_s: float = 0.0  # time the env loop waited for room (backpressure)


class TransitionSink(abc.ABC):
    """Where an actor's experience goes: the learner, over Zenoh
    (``actors.sender.TransitionSender``) or through a queue in this process
    (``actors.sender.QueueTransitionSink``)."""

    stats: SinkStats

    @abc.abstractmethod
    def add(
        self,
        obs,
        action,
        reward,
        next_obs,
        terminated: bool,
        policy_version: int,
        episode_end: bool | None = None,
    ) -> None:
        """One transition; ``terminated`` is False for a truncated episode, whose
        last step ``episode_end`` marks (default: ``terminated``)."""

    @abc.abstractmethod
    def add_episode(self, summary: dict) -> None:
        """A finished episode's summary, delivered with the transitions."""

    @abc.abstractmethod
    def close(self, timeout: float, limit: float | None = None) -> bool:
        """Deliver what is pending; True when nothing was left undelivered.
        ``timeout``: give up after that long without progress; ``limit``:
        after that long in all (a stop asked for by a signal)."""

    @property
    def unacked(self) -> int:
        """Batches handed over but not yet acknowledged."""
        return 0

    @property
    def unacked_transitions(self) -> int:
        """The env steps in those batches."""
        return 0


class WeightSource(abc.ABC):
    """Where an actor's policy weights come from: the learner over Zenoh
    (``actors.weights.WeightReceiver``) or in this process
    (``actors.weights.NewestWeights``). Only the newest version matters."""

    newest_seen: int = -1  # the newest version this source has heard of
    rejected: int = 0  # weights it refused (undecodable, or not fitting the network)
    obs_spec: dict | None = None  # the observation spec of the weights loaded last, if known

    @abc.abstractmethod
    def fetch(self, policy: Policy, timeout: float, stop: threading.Event | None = None) -> bool:
        """Load the current weights, waiting up to ``timeout`` seconds or
        until ``stop`` is set; False when none came."""

    @abc.abstractmethod
    def poll(self, policy: Policy) -> bool:
        """Swap in newer weights if there are any; never blocks."""

    def close(self) -> None:
        """Release what the source holds."""
