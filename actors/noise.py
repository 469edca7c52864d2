"""Ornstein-Uhlenbeck exploration noise (DDPG's, per Lillicrap et al.)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.config import param


@dataclass
class NoiseConfig:
    """OU noise added to the raw policy outputs while training."""

    theta: float = param(0.15, "mean reversion rate")
    sigma: float = param(
        0.1, "noise scale (stationary std sigma / sqrt(2 theta) = 0.18 per action at dt = 1)"
    )
    mu: float = param(0.0, "long-run mean")
    dt: float = param(1.0, "time step (in actions)")

    def __post_init__(self) -> None:
        if self.theta < 0 or self.sigma < 0 or self.dt <= 0:
            raise ValueError(f"noise: need theta, sigma >= 0 and dt > 0 in {self}")


class OUNoise:
    def __init__(self, cfg: NoiseConfig, size: int, rng: np.random.Generator) -> None:
        self.cfg, self.rng = cfg, rng
        self.state = np.full(size, cfg.mu)

    def reset(self) -> None:
        self.state[:] = self.cfg.mu

    def __call__(self) -> np.ndarray:
        c = self.cfg
        self.state += c.theta * (c.mu - self.state) * c.dt + c.sigma * np.sqrt(c.dt) * (
            self.rng.standard_normal(self.state.shape)
        )
        return self.state.copy()
