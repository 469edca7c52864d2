"""The actor's local policy copy and how new weights reach it.

Weights arrive on ``<ns>/learner/weights`` into a one-slot ring channel: only
the newest version is kept, older ones are dropped unread. The env loop swaps
them in between steps (never inside one). At start the actor asks the learner
for its current weights (``weights_query``) so it does not wait for the next
publication.
:class:`NewestWeights` is the same source inside one process.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np
import zenoh

from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import CodecError, decode, encode, unpack_weights
from curiosity_mapper.common.errors import SpecMismatch
from curiosity_mapper.common.interfaces import WeightSource
from curiosity_mapper.common.policy import LocalPolicy
from curiosity_mapper.common.signing import BadSignature, WeightsVerifier
from curiosity_mapper.common.spec import EnvironmentSpec

log = logging.getLogger("weights")


class WeightReceiver(WeightSource):
    """Weights from the learner over Zenoh. ``spec`` (the actor env's
    observation spec) goes with every weights query: a learner that has none
    yet adopts it, one with another refuses, and :meth:`fetch` raises that
    refusal as :class:`SpecMismatch` instead of waiting out its timeout."""

    def __init__(
        self,
        session: zenoh.Session,
        namespace: str,
        spec: EnvironmentSpec | None = None,
        verifier: WeightsVerifier | None = None,
    ) -> None:
        self.session, self.ns, self.spec = session, namespace, spec
        self.verifier = verifier  # None: weights are not signed in this run
        self.sub = session.declare_subscriber(
            keys.learner_weights(namespace), zenoh.handlers.RingChannel(1)
        )
        self.rejected = 0
        self.newest_seen = -1

    def fetch(
        self, policy: LocalPolicy, timeout: float, stop: threading.Event | None = None
    ) -> bool:
        """Ask the learner for its weights, retrying until ``timeout`` or a
        stop (a process told to stop while it waits for a learner stops now,
        not when the wait runs out)."""
        stop = stop or threading.Event()
        fields = {"obs_spec": self.spec.to_dict()} if self.spec is not None else {}
        query = encode("weights.query", **fields)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not stop.is_set():
            key = keys.learner_weights_query(self.ns)
            for reply in self.session.get(key, payload=query, timeout=2.0):
                if reply.ok is not None and self._apply(
                    reply.ok.payload, policy, reply.ok.attachment
                ):
                    return True
                if reply.ok is None and self.spec is not None:
                    self._refused(reply.err.payload)
            stop.wait(0.2)
        return False

    def _refused(self, payload) -> None:
        try:
            reason = decode(payload, expect="error")["reason"]
        except CodecError:
            return  # the network's error, not the learner's: ask again
        raise SpecMismatch(f"the learner refused this actor's weights query: {reason}")

    def poll(self, policy: LocalPolicy) -> bool:
        """Swap in the newest published weights, if newer than the policy's."""
        try:
            sample = self.sub.try_recv()
        except zenoh.ZError:
            return False
        return sample is not None and self._apply(sample.payload, policy, sample.attachment)

    def _apply(self, payload, policy: LocalPolicy, attachment=None) -> bool:
        if self.verifier is not None:
            try:
                self.verifier.verify(
                    self.ns,
                    payload.to_bytes(),
                    attachment.to_bytes() if attachment is not None else None,
                )
            except BadSignature as exc:
                self.rejected += 1
                log.error("weights refused: %s", exc)
                return False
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
        return load_checked(
            policy, msg["version"], msg["updates"], state, msg.get("obs_spec"), self.spec, self
        )

    def close(self) -> None:
        self.sub.undeclare()


def load_checked(
    policy: LocalPolicy,
    version: int,
    updates: int,
    state: dict,
    their_spec: dict | None,
    my_spec: EnvironmentSpec | None,
    source: WeightSource,
    strict: bool = False,
) -> bool:
    """Load weights into ``policy`` unless their spec or shapes do not fit
    (then count and log the refusal: a bad publication never stops an actor)."""
    try:
        if their_spec is not None and my_spec is not None:
            my_spec.check(
                EnvironmentSpec.from_dict(their_spec), "this actor's env", "the learner's network"
            )
        policy.load(version, updates, state)
        source.obs_spec = their_spec
    except SpecMismatch as exc:
        source.rejected += 1
        if strict:  # the first weights: nothing to act with, say why now
            raise
        log.error("weights refused: %s", exc)
        return False
    except (KeyError, RuntimeError, ValueError) as exc:
        source.rejected += 1
        log.error("weights do not fit the network: %s", exc)
        return False
    return True


class NewestWeights(WeightSource):
    """Weights in this process (``train --serial``, tests): the learner side
    calls :meth:`publish`, actors keep only the newest version, as over Zenoh."""

    def __init__(self, spec: EnvironmentSpec | None = None) -> None:
        self.spec = spec
        self._lock = threading.Lock()
        self._newest: tuple[int, int, dict, dict | None] | None = None
        self.rejected = 0
        self.newest_seen = -1

    def publish(
        self, version: int, updates: int, state: dict[str, np.ndarray], obs_spec: dict | None = None
    ) -> None:
        with self._lock:
            self._newest = (version, updates, {k: np.array(v) for k, v in state.items()}, obs_spec)
            self.newest_seen = max(self.newest_seen, version)

    def fetch(
        self, policy: LocalPolicy, timeout: float, stop: threading.Event | None = None
    ) -> bool:
        """Wait for the first weights; :class:`SpecMismatch` when they are for
        another observation."""
        stop = stop or threading.Event()
        deadline = time.monotonic() + timeout
        while not self._take(policy, strict=True):
            if time.monotonic() >= deadline or stop.wait(0.01):
                return False
        return True

    def poll(self, policy: LocalPolicy) -> bool:
        return self._take(policy, strict=False)

    def _take(self, policy: LocalPolicy, strict: bool) -> bool:
        with self._lock:
            newest = self._newest
        if newest is None or newest[0] <= policy.version:
            return False
        return load_checked(policy, *newest, self.spec, self, strict)
