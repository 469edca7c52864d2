"""DDPG updates (Lillicrap et al.; the paper's Eq. 1-3), top to bottom."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.learner.config import DDPGConfig
from curiosity_mapper.learner.networks import Actor, Critic


@dataclass
class Batch:
    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor  # 1 where s' is terminal (not for truncation)
    discount: torch.Tensor | None = None  # gamma^k of a k-step transition (None: gamma)


class DDPG:
    """Actor, critic, their targets and optimisers."""

    def __init__(
        self,
        cfg: DDPGConfig,
        obs_dim: int,
        obs_scale: np.ndarray,
        device: str = "cpu",
        seed: int = 0,
    ) -> None:
        torch.manual_seed(seed)
        self.cfg, self.device = cfg, torch.device(device)
        self.actor = Actor(obs_dim, cfg.hidden, cfg.layers, obs_scale).to(self.device)
        self.critic = Critic(obs_dim, cfg.hidden, cfg.layers, obs_scale).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        # One fused kernel per parameter for Adam (measured: the optimiser step
        # took a third of an update on the CPU as the for-each-op default).
        self.fused = self.device.type in ("cpu", "cuda")
        self.actor_opt = torch.optim.Adam(
            self.actor.parameters(), lr=cfg.actor_lr, fused=self.fused
        )
        self.critic_opt = torch.optim.Adam(
            self.critic.parameters(), lr=cfg.critic_lr, fused=self.fused
        )
        self._online = list(self.actor.parameters()) + list(self.critic.parameters())
        self._targets = list(self.actor_target.parameters()) + list(self.critic_target.parameters())
        self.updates = 0

    def target_value(self, b: Batch) -> torch.Tensor:
        """r + gamma (1 - terminated) Q'(s', mu'(s')) (Eq. 2), gamma^k for a k-step
        transition (r its discounted k-step return)."""
        cfg = self.cfg
        with torch.no_grad():
            next_q = self.critic_target(b.next_obs, self.actor_target(b.next_obs))
            discount = cfg.gamma if b.discount is None else b.discount
            return b.reward + discount * (1.0 - b.terminated) * next_q

    def update(self, b: Batch) -> dict[str, float]:
        cfg = self.cfg
        # Critic: TD target from the target networks (Eq. 2).
        target = self.target_value(b)
        q = self.critic(b.obs, b.action)
        critic_loss = F.mse_loss(q, target)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        self.updates += 1
        # Actor: deterministic policy gradient (Eq. 1), plus a small pull of the
        # pre-activations toward 0. Without it the paper's actor learning rate
        # (1e-3, ten times the critic's) drives the sigmoid/tanh heads into
        # saturation within a few thousand updates (measured: v = 0, w = -1 for
        # every state, a robot spinning on the spot), where dQ/da no longer
        # reaches the weights and no amount of exploration noise brings it back.
        # The critic's weights get no gradient from this loss (only the actor
        # steps on it), so autograd skips their weight products: ~10 % of the
        # update's matrix work.
        z = self.actor.pre_activation(b.obs)
        self.critic.requires_grad_(False)
        try:
            actor_loss = -self.critic(b.obs, self.actor.squash(z)).mean()
            penalty = cfg.preactivation_penalty * z.pow(2).mean()
            self.actor_opt.zero_grad(set_to_none=True)
            (actor_loss + penalty).backward()
        finally:
            self.critic.requires_grad_(True)
        self.actor_opt.step()
        # Targets: exponential moving average of the weights (Eq. 3), one
        # multi-tensor lerp over every pair.
        with torch.no_grad():
            torch._foreach_lerp_(self._targets, self._online, cfg.tau)
        return {
            "losses/critic": float(critic_loss.detach()),
            "losses/actor": float(actor_loss.detach()),
            "values/q_mean": float(q.detach().mean()),
            "values/preactivation_abs": float(z.detach().abs().mean()),
        }

    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict) -> None:
        if "critic2" in state:  # written with TD3's twin critics, an option since removed
            raise ConfigError(
                "checkpoint has twin critics (TD3's clipped double Q), which this version no "
                "longer trains (docs/log/removed-options.md): start a new run from it or use "
                "a version that had --ddpg.twin-critics"
            )
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        for opt in (self.actor_opt, self.critic_opt):
            for group in opt.param_groups:  # a checkpoint of the unfused kind keeps its state
                group["fused"], group["foreach"] = self.fused, None
        self.updates = int(state["updates"])

    def actor_weights(self) -> dict[str, np.ndarray]:
        """The actor's parameters and buffers as numpy arrays (for the wire)."""
        return {k: v.detach().cpu().numpy() for k, v in self.actor.state_dict().items()}
