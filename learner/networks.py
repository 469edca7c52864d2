"""The learner's networks: the policy network (``common/policy.py``, shared
with actors and serving) and the critic, section 4.3 of the paper.

Critic: the state into layer 1, the action concatenated into layer 2, 3 x 512
ReLU, a linear scalar. It scales the raw observation by the same fixed vector
as the actor.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from curiosity_mapper.common.policy import Actor

__all__ = ["Actor", "Critic"]


class Critic(nn.Module):
    def __init__(self, obs_dim: int, hidden: int, layers: int, obs_scale: np.ndarray) -> None:
        super().__init__()
        self.register_buffer("obs_scale", torch.as_tensor(obs_scale, dtype=torch.float32))
        self.first = nn.Linear(obs_dim, hidden)
        self.second = nn.Linear(hidden + 2, hidden)  # the action enters here
        rest = []
        for _ in range(max(layers - 2, 0)):
            rest += [nn.Linear(hidden, hidden), nn.ReLU()]
        self.rest = nn.Sequential(*rest)
        self.out = nn.Linear(hidden, 1)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.first(obs / self.obs_scale))
        h = torch.relu(self.second(torch.cat([h, action], dim=-1)))
        return self.out(self.rest(h)).squeeze(-1)
