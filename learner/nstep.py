"""n-step returns assembled from one actor's stream of one-step transitions.

The actors send what happened (s, a, r, s', terminated, episode_end); the
learner, which owns gamma and n, turns each step t into

    (s_t, a_t, R = sum_{i<k} gamma^i r_{t+i}, s_{t+k}, terminated_{t+k-1}, gamma^k)

with k = n, or fewer when the episode ended (terminated or truncated) or the
stream stopped before n more steps came. The TD target is then
R + gamma^k (1 - terminated) Q'(s_{t+k}, mu'(s_{t+k})), as in Ape-X and D4PG.
Every one-step transition yields exactly one n-step transition: a step waits in
the window until n - 1 more arrived or its episode ended, and ``flush`` (stream
replaced, learner stopping) bootstraps the waiting ones from the last s' seen.
With n = 1 the window passes batches through unchanged.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from curiosity_mapper.common.errors import ConfigError


class NStepWindow:
    def __init__(self, n: int, gamma: float) -> None:
        if n < 1:
            raise ConfigError(f"n-step needs n >= 1, got {n}")
        self.n, self.gamma = n, float(gamma)
        # (obs, action, reward, next_obs, terminated, origin): origin is the
        # step's id in the replay (learner/ingest.py), -1 when none is given
        self._steps: deque[tuple] = deque()
        self._out: list[tuple] = []

    @property
    def pending(self) -> int:
        return len(self._steps)

    def state(self) -> list[tuple]:
        """The waiting steps (a checkpoint keeps them: they are acknowledged)."""
        return list(self._steps)

    def restore(self, steps: list[tuple]) -> None:
        self._steps = deque(steps)

    def push(self, obs, action, reward, next_obs, terminated, episode_end, origin=None):
        """Add a batch of consecutive one-step transitions; returns the n-step
        transitions now complete as arrays (obs, action, reward, next_obs,
        terminated, discount, origin), possibly empty."""
        if origin is None:
            origin = np.full(len(reward), -1, np.int64)
        if self.n == 1:
            discount = np.full(len(reward), self.gamma, np.float32)
            return obs, action, reward, next_obs, terminated, discount, origin
        for i in range(len(reward)):
            self._steps.append(
                (
                    obs[i],
                    action[i],
                    float(reward[i]),
                    next_obs[i],
                    float(terminated[i]),
                    int(origin[i]),
                )
            )
            if terminated[i] or episode_end[i]:
                self._drain()
            elif len(self._steps) == self.n:
                self._emit_first()
        return self._take(obs.shape[1])

    def flush(self, obs_dim: int):
        """Emit every waiting step with the horizon it has (the stream ended)."""
        self._drain()
        return self._take(obs_dim)

    def _emit_first(self) -> None:
        ret = 0.0
        for i, step in enumerate(self._steps):
            ret += self.gamma**i * step[2]
        first, last = self._steps[0], self._steps[-1]
        k = len(self._steps)
        self._out.append((first[0], first[1], ret, last[3], last[4], self.gamma**k, first[5]))
        self._steps.popleft()

    def _drain(self) -> None:
        while self._steps:
            self._emit_first()

    def _take(self, obs_dim: int):
        out, self._out = self._out, []
        if not out:
            empty = np.zeros(0, np.float32)
            return (
                np.zeros((0, obs_dim), np.float32),
                np.zeros((0, 2), np.float32),
                empty,
                np.zeros((0, obs_dim), np.float32),
                empty,
                empty,
                np.zeros(0, np.int64),
            )
        obs, act, ret, nxt, term, disc, origin = zip(*out, strict=True)
        f32 = np.float32
        return (
            np.asarray(obs, f32),
            np.asarray(act, f32),
            np.asarray(ret, f32),
            np.asarray(nxt, f32),
            np.asarray(term, f32),
            np.asarray(disc, f32),
            np.asarray(origin, np.int64),
        )
