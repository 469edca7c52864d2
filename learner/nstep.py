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

A batch is handled as arrays (the waiting steps, then the new ones): each
step's horizon ends n - 1 steps on or at its episode's end, whichever comes
first; the steps whose horizon is complete go out in stream order, the rest
wait. The returns are summed in float64 in the order i = 0, 1, ..., as a plain
loop over the steps does (``tests/test_nstep.py`` holds that twin).
"""

from __future__ import annotations

import numpy as np

from curiosity_mapper.common.errors import ConfigError

# The waiting steps' columns: obs, action, reward, next_obs, terminated, origin
# (the step's id in the replay, learner/ingest.py; -1 when none is given).
FIELDS = ("obs", "action", "reward", "next_obs", "terminated", "origin")


class NStepWindow:
    def __init__(self, n: int, gamma: float) -> None:
        if n < 1:
            raise ConfigError(f"n-step needs n >= 1, got {n}")
        self.n, self.gamma = n, float(gamma)
        self._steps: dict[str, np.ndarray] | None = None  # fewer than n, no episode end
        self._powers = np.array([self.gamma**k for k in range(n + 1)])  # as Python's pow

    @property
    def pending(self) -> int:
        return 0 if self._steps is None else len(self._steps["reward"])

    def state(self) -> dict | None:
        """The waiting steps (a checkpoint keeps them: they are acknowledged)."""
        return None if self._steps is None else {k: v.copy() for k, v in self._steps.items()}

    def restore(self, steps: dict | None) -> None:
        self._steps = None if not steps else {k: np.asarray(v) for k, v in steps.items()}

    def push(self, obs, action, reward, next_obs, terminated, episode_end, origin=None):
        """Add a batch of consecutive one-step transitions; returns the n-step
        transitions now complete as arrays (obs, action, reward, next_obs,
        terminated, discount, origin), possibly empty."""
        if origin is None:
            origin = np.full(len(reward), -1, np.int64)
        if self.n == 1:
            discount = np.full(len(reward), self.gamma, np.float32)
            return obs, action, reward, next_obs, terminated, discount, origin
        new = {
            "obs": np.asarray(obs, np.float32),
            "action": np.asarray(action, np.float32),
            "reward": np.asarray(reward, np.float32),
            "next_obs": np.asarray(next_obs, np.float32),
            "terminated": np.asarray(terminated, np.float32),
            "origin": np.asarray(origin, np.int64),
        }
        ends = np.asarray(terminated, bool) | np.asarray(episode_end, bool)
        if self._steps is not None:
            p = self.pending
            new = {k: np.concatenate([self._steps[k], new[k]]) for k in FIELDS}
            ends = np.concatenate([np.zeros(p, bool), ends])
        return self._emit(new, ends, stream_ended=False)

    def flush(self, obs_dim: int):
        """Emit every waiting step with the horizon it has (the stream ended)."""
        if self._steps is None:
            return _empty(obs_dim)
        steps, self._steps = self._steps, None
        return self._emit(steps, np.zeros(len(steps["reward"]), bool), stream_ended=True)

    def _emit(self, steps: dict, ends: np.ndarray, stream_ended: bool):
        length = len(steps["reward"])
        t = np.arange(length)
        end_at = np.flatnonzero(ends)
        episode_end = np.full(length, -1)  # the first episode end at or after t, if any
        if len(end_at):
            after = np.searchsorted(end_at, t)
            found = after < len(end_at)
            episode_end[found] = end_at[after[found]]
        horizon = t + self.n - 1
        ready = (episode_end >= 0) | (horizon <= length - 1) | stream_ended
        last = np.where(episode_end >= 0, np.minimum(horizon, episode_end), horizon)
        last = np.minimum(last, length - 1)
        keep = ~ready
        self._steps = {k: v[keep] for k, v in steps.items()} if keep.any() else None
        t, last = t[ready], last[ready]
        k = last - t + 1
        rewards = steps["reward"].astype(np.float64)
        ret = np.zeros(len(t))
        for i in range(self.n):
            inside = i < k
            ret[inside] += self.gamma**i * rewards[t[inside] + i]
        discount = self._powers[k]
        return (
            steps["obs"][t],
            steps["action"][t],
            ret.astype(np.float32),
            steps["next_obs"][last],
            steps["terminated"][last],
            discount.astype(np.float32),
            steps["origin"][t],
        )


def _empty(obs_dim: int):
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
