"""Hand-written policies over the env's observation: a reactive wanderer (for
demos and benchmarks) and uniform random actions (a baseline)."""

from __future__ import annotations

import numpy as np


class WanderPolicy:
    """Drive forward; when something is close ahead, turn toward the most open
    sector. Deterministic given its seed; knows nothing of the map."""

    def __init__(self, beams: int = 80, seed: int = 0, clearance: float = 0.7) -> None:
        self.beams = beams
        self.clearance = clearance
        self.rng = np.random.default_rng(seed)
        self._turn = 1.0
        ahead = np.arange(beams)
        ahead = np.minimum(ahead, beams - ahead)  # beam distance from straight ahead
        self._front = ahead <= beams // 16

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        ranges = obs[: self.beams]
        front = float(ranges[self._front].min())
        if front > self.clearance:
            if self.rng.random() < 0.05:
                self._turn = -self._turn
            return np.array([1.0, 0.25 * self._turn * self.rng.random()], np.float32)
        # Most open direction: sum of ranges on the left vs the right half.
        left = ranges[1 : self.beams // 2].sum()
        right = ranges[self.beams // 2 + 1 :].sum()
        self._turn = 1.0 if left >= right else -1.0
        return np.array([0.0, self._turn], np.float32)


class RandomPolicy:
    """Uniform random raw outputs."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.array([self.rng.random(), self.rng.uniform(-1, 1)], np.float32)
