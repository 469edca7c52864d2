"""The learner's typed config: DDPG as the paper's Table 2, plus the system."""

from __future__ import annotations

from dataclasses import dataclass

from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError


@dataclass
class DDPGConfig:
    """DDPG (paper section 4.3, Table 2)."""

    hidden: int = param(512, "units per hidden layer (paper: 512)")
    layers: int = param(3, "hidden layers (paper: 3)")
    actor_lr: float = param(1e-3, "actor Adam learning rate (Table 2 as printed)")
    critic_lr: float = param(1e-4, "critic Adam learning rate (Table 2 as printed)")
    gamma: float = param(0.99, "discount factor")
    batch_size: int = param(64, "transitions per update")
    tau: float = param(0.005, "soft target update rate (1 - EMA decay; the paper gives none)")
    n_step: int = param(
        5,
        "TD targets from n-step returns, assembled by the learner from each actor's "
        "stream (1: the paper's one-step DDPG; with 5 the critic's Q follows the returns paid)",
    )
    preactivation_penalty: float = param(
        1e-2,
        "actor loss += this x mean squared pre-activation: keeps the sigmoid/tanh heads "
        "out of saturation, where their gradient vanishes and the policy freezes (0: off)",
    )

    def __post_init__(self) -> None:
        if self.hidden < 1 or self.layers < 2 or self.batch_size < 1:
            raise ConfigError(f"ddpg: need hidden >= 1, layers >= 2, batch_size >= 1 in {self}")
        if self.n_step < 1 or self.n_step > 100:
            raise ConfigError(f"ddpg: need 1 <= n_step <= 100 in {self}")
        if not (0 < self.tau <= 1 and 0 <= self.gamma <= 1):
            raise ConfigError(f"ddpg: need 0 < tau <= 1 and 0 <= gamma <= 1 in {self}")


@dataclass
class ReplayConfig:
    """Replay buffer and the samples-per-insert rate limiter."""

    capacity: int = param(1_000_000, "transitions kept (paper: 1e6)")
    min_size: int = param(1000, "no updates before this many transitions arrived")
    samples_per_insert: float = param(
        64.0, "target sampled transitions per inserted one: 64 = one update per step (0: no limit)"
    )
    spi_tolerance: float = param(
        2000.0, "how far (in samples) the learner may run ahead before it waits"
    )
    max_insert_lead: int = param(
        1000,
        "how far (in transitions) the actors may run ahead of the learner before their "
        "acks are held back (backpressure; 0: never)",
    )
    max_ack_delay: float = param(
        10.0,
        "held acks go anyway once the learner has sampled nothing for this long, seconds "
        "(while it samples they wait for the lead to shrink)",
    )
    persist: bool = param(
        True,
        "keep the replay in memory-mapped files under OUT/replay, saved with every "
        "checkpoint: --resume continues with the same transitions (off: in memory only)",
    )

    durable: bool = param(
        True,
        "acknowledge a batch only once it is in the write-ahead log OUT/wal (appended and "
        "fdatasync'ed): an acked transition survives a kill -9 of the learner (with persist; "
        "off: what came after the last checkpoint is lost with a kill)",
    )

    def __post_init__(self) -> None:
        if self.capacity < 1 or self.min_size < 1 or self.samples_per_insert < 0:
            raise ConfigError(f"replay: bad capacity/min_size/samples_per_insert in {self}")
