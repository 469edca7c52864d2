"""The actor's local policy copy and how new weights reach it.

Weights arrive on ``<ns>/learner/weights`` into a one-slot ring channel: only
the newest version is kept, older ones are dropped unread. The env loop swaps
them in between steps (never inside one). At start the actor asks the learner
for its current weights (``weights_query``) so it does not wait for the next
publication.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import torch
import zenoh

from common import keys
from common.codec import CodecError, decode, unpack_weights
from common.interfaces import Policy, WeightSource
from learner.networks import Actor

log = logging.getLogger("weights")


def actor_from_state(state: dict[str, np.ndarray]) -> Actor:
    """Rebuild the network from the shapes in a state dict."""
    obs_dim = state["body.0.weight"].shape[1]
    hidden = state["body.0.weight"].shape[0]
    layers = sum(1 for k in state if k.startswith("body.") and k.endswith(".weight"))
    actor = Actor(obs_dim, hidden, layers, state["obs_scale"])
    actor.load_state_dict({k: torch.as_tensor(np.array(v)) for k, v in state.items()})
    actor.eval()
    return actor


class LocalPolicy(Policy):
    """A versioned copy of the actor network, run on the CPU."""

    def __init__(self) -> None:
        self.actor: Actor | None = None
        self.version = -1
        self.learner_updates = 0

    def load(self, version: int, updates: int, state: dict[str, np.ndarray]) -> None:
        if self.actor is None:
            self.actor = actor_from_state(state)
        else:
            self.actor.load_state_dict({k: torch.as_tensor(np.array(v)) for k, v in state.items()})
        self.version, self.learner_updates = version, updates

    @torch.no_grad()
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.actor(torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()


class WeightReceiver(WeightSource):
    def __init__(self, session: zenoh.Session, namespace: str) -> None:
        self.session, self.ns = session, namespace
        self.sub = session.declare_subscriber(keys.learner_weights(namespace),
                                              zenoh.handlers.RingChannel(1))  # fmt: skip
        self.rejected = 0
        self.newest_seen = -1

    def fetch(self, policy: LocalPolicy, timeout: float) -> bool:
        """Ask the learner for its weights, retrying until ``timeout``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for reply in self.session.get(keys.learner_weights_query(self.ns), timeout=2.0):
                if reply.ok is not None and self._apply(reply.ok.payload, policy):
                    return True
            time.sleep(0.2)
        return False

    def poll(self, policy: LocalPolicy) -> bool:
        """Swap in the newest published weights, if newer than the policy's."""
        try:
            sample = self.sub.try_recv()
        except zenoh.ZError:
            return False
        return sample is not None and self._apply(sample.payload, policy)

    def _apply(self, payload, policy: LocalPolicy) -> bool:
        try:
            msg = decode(payload, expect="weights")
            state = unpack_weights(msg["flat"], msg["spec"])
        except CodecError as exc:
            self.rejected += 1
            log.error("ignoring bad weights: %s", exc)
            return False
        self.newest_seen = max(self.newest_seen, msg["version"])
        if msg["version"] <= policy.version:
            return False
        try:
            policy.load(msg["version"], msg["updates"], state)
        except (KeyError, RuntimeError, ValueError) as exc:
            self.rejected += 1
            log.error("weights do not fit the network: %s", exc)
            return False
        return True

    def close(self) -> None:
        self.sub.undeclare()
