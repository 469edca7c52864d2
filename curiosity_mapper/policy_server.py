"""The policy server's core: the network it serves and its inference queue.

Both interfaces of ``serve`` stand on it, the Zenoh queryable
(:mod:`~curiosity_mapper.serve`) and the HTTP servers
(:mod:`~curiosity_mapper.serve_http`); neither imports the other's module for
it. :class:`PolicyServer` holds one immutable (network, version) pair, swapped
by a single assignment, and checks and answers observations;
:class:`Batcher` is the one queue every client's requests go into, answered
by one forward pass per batch (see :mod:`~curiosity_mapper.serve` on why the
row-wise kernel makes an answer independent of its batch).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from curiosity_mapper.common.policy import Actor
from curiosity_mapper.common.rowwise import RowwiseActor
from curiosity_mapper.common.spec import EnvironmentSpec

log = logging.getLogger("serve")

ANSWER_TIMEOUT_S = 30.0
# The HTTP servers serve_http builds; here so that ServeConfig can check a
# name without importing the servers.
HTTP_SERVERS = ("aiohttp", "uvicorn", "stdlib")


class BadRequest(ValueError):
    """A request the server refuses; ``status`` is the HTTP code."""

    def __init__(self, reason: str, status: int = 400) -> None:
        super().__init__(reason)
        self.status = status


class Overloaded(BadRequest):
    """The inference queue is full: try again shortly (HTTP 503)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason, 503)

    @classmethod
    def no_answer(cls, timeout: float) -> Overloaded:
        """A request whose inference pass did not come within ``timeout`` s."""
        return cls(f"no answer within {timeout:.0f} s: the server is overloaded")


@dataclass(frozen=True)
class Served:
    actor: Actor
    version: int
    rows: RowwiseActor  # the same weights, laid out for the row-wise kernel


class PolicyServer:
    """Validation, inference and the swap; no transport."""

    def __init__(self, actor: Actor, meta: dict, version: int, source: str, max_batch: int):
        self.meta, self.source, self.max_batch = meta, source, max_batch
        self.spec = EnvironmentSpec.from_meta(meta)
        self.obs_dim = self.spec.obs_dim
        self.current = Served(actor, version, RowwiseActor(actor))
        self.current.rows.act(np.zeros((1, self.obs_dim), np.float32))  # compile it now
        self.started = time.monotonic()
        self.requests = 0
        self.rejected = 0
        self.forwards = 0  # forward passes: requests / forwards is the mean batch
        self.rows = 0
        self._count = threading.Lock()

    def swap(self, actor: Actor, version: int) -> None:
        actor.eval()
        self.current = Served(actor, version, RowwiseActor(actor))  # one assignment: atomic

    def observations(self, value) -> tuple[np.ndarray, bool]:
        """(rows, batched) from JSON-ish input, or BadRequest saying why."""
        if not isinstance(value, list) or not value:
            raise BadRequest("'observation' must be a non-empty list of numbers (or of lists)")
        batched = isinstance(value[0], list)
        rows = value if batched else [value]
        if len(rows) > self.max_batch:
            raise BadRequest(f"batch of {len(rows)} observations exceeds {self.max_batch}", 413)
        for i, row in enumerate(rows):
            if not isinstance(row, list) or len(row) != self.obs_dim:
                got = len(row) if isinstance(row, list) else type(row).__name__
                raise BadRequest(f"observation {i} has {got} values, expected {self.obs_dim}")
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row):
                raise BadRequest(f"observation {i} holds something that is not a number")
        try:
            obs = np.asarray(rows, dtype=np.float64)
        except OverflowError:  # a JSON integer beyond a double's range
            raise BadRequest("an observation holds a number too large for a double") from None
        return self.check(obs), batched

    def check(self, obs: np.ndarray) -> np.ndarray:
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim or obs.shape[0] < 1:
            raise BadRequest(f"observations of shape {obs.shape}, expected (n, {self.obs_dim})")
        if obs.shape[0] > self.max_batch:
            raise BadRequest(f"batch of {obs.shape[0]} observations exceeds {self.max_batch}", 413)
        bad = ~np.isfinite(obs)
        if bad.any():
            row, col = map(int, np.argwhere(bad)[0])
            raise BadRequest(f"observation {row} has a NaN or infinite value at index {col}")
        return obs.astype(np.float32)

    def act(self, obs: np.ndarray, requests: int = 1) -> tuple[np.ndarray, int]:
        """Actions for ``obs`` (the rows of ``requests`` requests) from one
        row-wise pass of one version."""
        served = self.current  # read once: one version answers the whole batch
        n = obs.shape[0]
        actions = served.rows.act(obs)
        with self._count:
            self.requests += requests
            self.forwards += 1
            self.rows += n
        return actions, served.version

    def refused(self) -> None:
        with self._count:
            self.rejected += 1

    def health(self) -> dict:
        return {
            "status": "ok",
            "policy_version": self.current.version,
            "uptime_s": round(time.monotonic() - self.started, 1),
            "requests": self.requests,
            "rejected": self.rejected,
            "forwards": self.forwards,
            "rows": self.rows,
        }

    def info(self) -> dict:
        return {
            "observation_size": self.obs_dim,
            "observation_spec": self.spec.to_dict(),
            "observation_layout": self.spec.layout(),
            "action": self.spec.action(),
            "policy_version": self.current.version,
            "source": self.source,
            "network": {"hidden": self.meta.get("hidden"), "layers": self.meta.get("layers")},
            "trained": self.meta.get("trained"),
            "max_batch": self.max_batch,
        }


# -- batching -------------------------------------------------------------------

Done = Callable[[np.ndarray, int], None]  # (actions, policy version)


class Batcher:
    """One queue for every client, one inference thread (module docstring).

    Tried and dropped: letting a request that finds the queue empty run its
    pass in its own thread. It saved the hand-off for one client, but the
    serial fronts (aiohttp's loop, Zenoh's callback thread) then always
    found the queue empty and never batched: at 128 connections 1,101
    against 1,815 req/s (HTTP, aiohttp) and 1,733 against 3,197 (Zenoh), one
    sitting, and no better for one client (p99 2.53 against 1.64 ms)."""

    def __init__(
        self,
        server: PolicyServer,
        max_rows: int,
        window_ms: float = 0.0,
        max_queue: int = 1024,
    ) -> None:
        self.server, self.max_rows, self.window = server, max_rows, window_ms / 1000.0
        self.max_queue = max_queue
        self._queue: deque[tuple[np.ndarray, Done]] = deque()
        self._cv = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="inference", daemon=True)
        self._thread.start()

    def submit(self, obs: np.ndarray, done: Done) -> None:
        """Queue ``obs`` (one request's rows); ``done`` is called from the
        inference thread. :class:`Overloaded` when the queue is full or the
        server is shutting down."""
        with self._cv:
            if self._closed:
                raise Overloaded("the server is shutting down: retry on another")
            if len(self._queue) >= self.max_queue:
                self.server.refused()
                raise Overloaded(
                    f"{self.max_queue} requests are waiting for inference: retry shortly"
                )
            self._queue.append((obs, done))
            self._cv.notify_all()

    def act(self, obs: np.ndarray, timeout: float = ANSWER_TIMEOUT_S) -> tuple[np.ndarray, int]:
        """Submit and wait: the answer of the pass this request joined."""
        answered = threading.Event()
        out: list = []

        def done(actions: np.ndarray, version: int) -> None:
            out.append((actions, version))
            answered.set()

        self.submit(obs, done)
        if not answered.wait(timeout):
            raise Overloaded.no_answer(timeout)
        return out[0]

    def _take(self) -> list[tuple[np.ndarray, Done]] | None:
        """The next batch, or None once closed and empty."""
        with self._cv:
            while not self._queue and not self._closed:
                self._cv.wait()
            if not self._queue:
                return None
            batch, rows = [], 0
            deadline = time.monotonic() + self.window
            while rows < self.max_rows:
                if not self._queue:
                    wait = deadline - time.monotonic()
                    if wait <= 0 or self._closed:
                        break
                    self._cv.wait(wait)  # the window: stragglers join this pass
                    continue
                if batch and rows + len(self._queue[0][0]) > self.max_rows:
                    break  # the next pass takes it
                item = self._queue.popleft()
                batch.append(item)
                rows += len(item[0])
            return batch

    def _run(self) -> None:
        while True:
            batch = self._take()
            if batch is None:
                return
            try:
                self._answer(batch)
            except Exception:  # a bad pass must not stop the loop; each waiter times out
                log.exception("inference failed for a batch of %d requests", len(batch))
            # Nothing of an answered request may outlive its answer: a Zenoh
            # query ends (its final reply) only when its last reference goes.
            batch.clear()
            del batch

    def _answer(self, batch: list[tuple[np.ndarray, Done]]) -> None:
        obs = batch[0][0] if len(batch) == 1 else np.concatenate([b[0] for b in batch])
        actions, version = self.server.act(obs, requests=len(batch))
        start = 0
        for rows, done in batch:
            try:
                done(actions[start : start + len(rows)], version)
            except Exception:  # one client's reply failing must not starve the others
                log.exception("answering one request of a batch of %d failed", len(batch))
            start += len(rows)

    def close(self) -> None:
        """Answer what waits, then stop the inference thread."""
        with self._cv:
            self._closed = True
            self._cv.notify_all()
        self._thread.join(timeout=5)


# -- Zenoh --------------------------------------------------------------------
