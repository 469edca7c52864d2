"""Exploration for the actors: DDPG's Ornstein-Uhlenbeck action noise, and
adaptive parameter-space noise (Plappert et al., 2018).

Both sit behind one small interface, :class:`Exploration`: ``reset`` at the
start of an episode, ``weights_changed`` after the actor swapped in new
weights, and ``act`` for the action to execute. DDPG is off-policy, so the
learner never needs to know which one produced the executed actions.

Action noise perturbs every action independently (OU correlates it over ~1 /
theta actions): the robot wobbles around the policy's route but rarely takes
a different one. Parameter noise perturbs the actor's weights once per episode,
so the perturbed policy behaves differently *and consistently* for a whole
episode (turns the other way at the same junction, every time it is there), and
it still reacts to its LiDAR the way the network does. Its scale is adapted so
that the perturbed actions stay at a target distance ``param_delta`` from the
unperturbed ones on recently seen states.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np
import torch

from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.policy import greedy_action

NOISE_KINDS = ("ou", "param", "param+ou")


@dataclass
class NoiseConfig:
    """Exploration while training."""

    kind: str = param(
        "param",
        "exploration: OU action noise, parameter noise on the actor's weights (reaches rooms "
        "OU noise does not), or both",
        choices=list(NOISE_KINDS),
    )
    theta: float = param(0.15, "OU mean reversion rate")
    sigma: float = param(
        0.1, "OU noise scale (stationary std sigma / sqrt(2 theta) = 0.18 per action at dt = 1)"
    )
    mu: float = param(0.0, "OU long-run mean")
    dt: float = param(1.0, "OU time step (in actions)")
    param_delta: float = param(
        0.2, "parameter noise: target RMS distance between perturbed and clean actions"
    )
    param_sigma: float = param(0.05, "parameter noise: initial weight perturbation std")
    param_adapt_every: int = param(25, "parameter noise: actions between scale adaptations")
    param_adapt_factor: float = param(1.05, "parameter noise: scale change per adaptation")
    param_states: int = param(256, "parameter noise: recent states kept to measure the distance")
    decay_until_version: int = param(
        800,
        "anneal the exploration linearly over the policy versions up to this one (0: constant); "
        "it scales the OU sigma and the parameter-noise target distance",
    )
    final_scale: float = param(0.25, "the fraction of the exploration kept after the anneal")

    def __post_init__(self) -> None:
        if self.kind not in NOISE_KINDS:
            kinds = ", ".join(NOISE_KINDS)
            raise ConfigError(f"noise: kind must be one of {kinds}, got {self.kind!r}")
        if self.theta < 0 or self.sigma < 0 or self.dt <= 0:
            raise ConfigError(f"noise: need theta, sigma >= 0 and dt > 0 in {self}")
        if self.param_delta <= 0 or self.param_sigma <= 0 or self.param_adapt_factor <= 1:
            raise ConfigError(
                "noise: need param_delta > 0, param_sigma > 0, param_adapt_factor > 1"
            )
        if self.param_adapt_every < 1 or self.param_states < 1:
            raise ConfigError("noise: need param_adapt_every >= 1 and param_states >= 1")
        if self.decay_until_version < 0 or not 0.0 < self.final_scale <= 1.0:
            raise ConfigError("noise: need decay_until_version >= 0 and 0 < final_scale <= 1")

    def scale(self, version: int) -> float:
        """How much of the configured exploration an episode with policy
        ``version`` gets: 1 at version 0, falling linearly to ``final_scale``
        at ``decay_until_version`` (the learner's clock, so a resumed run and
        any number of actors follow one schedule), then constant."""
        if self.decay_until_version == 0:
            return 1.0
        progress = min(max(version, 0) / self.decay_until_version, 1.0)
        return 1.0 - (1.0 - self.final_scale) * progress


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


class Exploration(abc.ABC):
    """How an actor turns its policy into the actions it executes."""

    scale = 1.0  # the share of the configured noise this episode gets

    def reset(self, actor: torch.nn.Module, version: int = 0) -> None:
        """A new episode begins with this network (policy ``version``)."""

    def weights_changed(self, actor: torch.nn.Module) -> None:
        """The network's weights were replaced (between two steps)."""

    @abc.abstractmethod
    def act(self, actor: torch.nn.Module, obs: np.ndarray) -> np.ndarray:
        """The raw action to execute for ``obs`` (before clipping to the action box)."""

    def stats(self) -> dict:
        return {}


class ActionNoise(Exploration):
    """policy(s) + OU noise."""

    def __init__(self, cfg: NoiseConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.ou = OUNoise(cfg, 2, rng)

    def reset(self, actor: torch.nn.Module, version: int = 0) -> None:
        self.scale = self.cfg.scale(version)
        self.ou.reset()

    def act(self, actor: torch.nn.Module, obs: np.ndarray) -> np.ndarray:
        # OU is linear in sigma (from mu = 0): scaling its output scales sigma.
        return greedy_action(actor, obs) + self.scale * self.ou()

    def stats(self) -> dict:
        return {"scale": round(self.scale, 3)} if self.cfg.decay_until_version else {}


class ParameterNoise(Exploration):
    """A perturbed copy of the actor, theta + sigma * eps with eps ~ N(0, I)
    drawn once per episode (kept when new weights arrive, so the episode's
    perturbation stays the same direction), sigma adapted multiplicatively every
    ``param_adapt_every`` actions: down when the RMS distance between perturbed
    and clean actions on the last ``param_states`` states exceeds
    ``param_delta`` (times the episode's :meth:`NoiseConfig.scale`), up
    otherwise. With ``with_ou`` OU noise is added on top (scaled the same way).
    """

    def __init__(self, cfg: NoiseConfig, rng: np.random.Generator, with_ou: bool = False) -> None:
        self.cfg = cfg
        self.sigma = cfg.param_sigma
        self.gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        self.ou = OUNoise(cfg, 2, rng) if with_ou else None
        self.perturbed: torch.nn.Module | None = None
        self.eps: list[torch.Tensor] = []
        self.states: np.ndarray | None = None
        self.filled = self.cursor = self.since_adapt = 0
        self.distance = float("nan")

    def _perturbable(self, module: torch.nn.Module) -> list[torch.nn.Parameter]:
        return list(module.parameters())  # weights and biases; obs_scale is a buffer

    @torch.no_grad()
    def _apply(self, actor: torch.nn.Module) -> None:
        if self.perturbed is None or not self.eps:
            return
        for clean, noisy, eps in zip(
            self._perturbable(actor), self._perturbable(self.perturbed), self.eps, strict=True
        ):
            torch.add(clean, eps, alpha=self.sigma, out=noisy)

    def reset(self, actor: torch.nn.Module, version: int = 0) -> None:
        self.scale = self.cfg.scale(version)
        if self.perturbed is None:
            import copy

            self.perturbed = copy.deepcopy(actor)
            self.perturbed.eval()
        self.eps = [torch.randn(p.shape, generator=self.gen) for p in self._perturbable(actor)]
        self._apply(actor)
        if self.ou is not None:
            self.ou.reset()

    def weights_changed(self, actor: torch.nn.Module) -> None:
        self._apply(actor)

    def _remember(self, obs: np.ndarray) -> None:
        if self.states is None:
            self.states = np.zeros((self.cfg.param_states, obs.shape[0]), np.float32)
        self.states[self.cursor] = obs
        self.cursor = (self.cursor + 1) % len(self.states)
        self.filled = min(self.filled + 1, len(self.states))

    @torch.no_grad()
    def measure(self, actor: torch.nn.Module) -> float:
        """RMS action distance between the perturbed and the clean actor."""
        batch = torch.as_tensor(self.states[: self.filled])
        return float(torch.sqrt(((actor(batch) - self.perturbed(batch)) ** 2).mean()))

    def _adapt(self, actor: torch.nn.Module) -> None:
        self.distance = self.measure(actor)
        f = self.cfg.param_adapt_factor
        target = self.cfg.param_delta * self.scale
        self.sigma = self.sigma / f if self.distance > target else self.sigma * f
        self._apply(actor)

    def act(self, actor: torch.nn.Module, obs: np.ndarray) -> np.ndarray:
        if self.perturbed is None:
            self.reset(actor)
        self._remember(obs)
        self.since_adapt += 1
        if self.since_adapt >= self.cfg.param_adapt_every:
            self.since_adapt = 0
            self._adapt(actor)
        action = greedy_action(self.perturbed, obs)
        return action + self.scale * self.ou() if self.ou is not None else action

    def stats(self) -> dict:
        out = {"param_sigma": round(self.sigma, 5)}
        if self.cfg.decay_until_version:
            out["scale"] = round(self.scale, 3)
        if np.isfinite(self.distance):
            out["param_distance"] = round(self.distance, 4)
        return out


def make_exploration(cfg: NoiseConfig, rng: np.random.Generator) -> Exploration:
    if cfg.kind == "ou":
        return ActionNoise(cfg, rng)
    return ParameterNoise(cfg, rng, with_ou=cfg.kind == "param+ou")
