"""DDPG updates (Lillicrap et al.; the paper's Eq. 1-3), top to bottom."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from learner.config import DDPGConfig
from learner.networks import Actor, Critic


@dataclass
class Batch:
    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor  # 1 where s' is terminal (not for truncation)


class DDPG:
    """Actor, critic, their targets and optimisers."""

    def __init__(self, cfg: DDPGConfig, obs_dim: int, obs_scale: np.ndarray,
                 device: str = "cpu", seed: int = 0) -> None:  # fmt: skip
        torch.manual_seed(seed)
        self.cfg, self.device = cfg, torch.device(device)
        self.actor = Actor(obs_dim, cfg.hidden, cfg.layers, obs_scale).to(self.device)
        self.critic = Critic(obs_dim, cfg.hidden, cfg.layers, obs_scale).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr)
        self.updates = 0

    def update(self, b: Batch) -> dict[str, float]:
        cfg = self.cfg
        # Critic: TD target from the target networks (Eq. 2).
        with torch.no_grad():
            next_q = self.critic_target(b.next_obs, self.actor_target(b.next_obs))
            target = b.reward + cfg.gamma * (1.0 - b.terminated) * next_q
        q = self.critic(b.obs, b.action)
        critic_loss = F.mse_loss(q, target)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        # Actor: deterministic policy gradient (Eq. 1), plus a small pull of the
        # pre-activations toward 0. Without it the paper's actor learning rate
        # (1e-3, ten times the critic's) drives the sigmoid/tanh heads into
        # saturation within a few thousand updates (measured: v = 0, w = -1 for
        # every state, a robot spinning on the spot), where dQ/da no longer
        # reaches the weights and no amount of exploration noise brings it back.
        z = self.actor.pre_activation(b.obs)
        actor_loss = -self.critic(b.obs, self.actor.squash(z)).mean()
        penalty = cfg.preactivation_penalty * z.pow(2).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        (actor_loss + penalty).backward()
        self.actor_opt.step()
        # Targets: exponential moving average of the weights (Eq. 3).
        with torch.no_grad():
            for net, tgt in ((self.actor, self.actor_target), (self.critic, self.critic_target)):
                for p, tp in zip(net.parameters(), tgt.parameters(), strict=True):
                    tp.lerp_(p, cfg.tau)
        self.updates += 1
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
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.updates = int(state["updates"])

    def actor_weights(self) -> dict[str, np.ndarray]:
        """The actor's parameters and buffers as numpy arrays (for the wire)."""
        return {k: v.detach().cpu().numpy() for k, v in self.actor.state_dict().items()}
