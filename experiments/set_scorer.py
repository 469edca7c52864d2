"""The set-aware scorer the imitation students were (``imitate_teacher.py``):
a linear prior plus an MLP residual over each candidate's features and the
set's mean and max. None of its students beat info-gain, so it left the
product; it lives here for the experiments that trained it.

    score_i = phi_i @ prior + MLP([phi_i, mean_j phi_j, max_j phi_j] / scale)

The MLP's last layer starts at zero, so an untrained scorer ranks exactly as
its prior does (info-gain's rule).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from curiosity_mapper.actors.explorer.chooser import FEATURES, info_gain_weights
from curiosity_mapper.actors.explorer.region import FEATURE_SCALE


class SetScorer(nn.Module):
    """A linear prior plus a set-aware MLP residual (zero at the start)."""

    def __init__(self, hidden: int = 64) -> None:
        super().__init__()
        f = len(FEATURES)
        self.hidden = hidden
        prior = info_gain_weights(0.1)  # a file's own prior comes with its state dict
        self.register_buffer("prior", torch.as_tensor(prior, dtype=torch.float64))
        self.register_buffer("scale", torch.as_tensor(FEATURE_SCALE, dtype=torch.float32))
        self.mlp = nn.Sequential(
            nn.Linear(3 * f, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU()
        )
        self.head = nn.Linear(hidden, 1)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def residual(self, phi: torch.Tensor) -> torch.Tensor:
        """The learned part of one set's scores (``(n, F)`` -> ``(n,)``)."""
        x = phi / self.scale
        context = torch.cat([x.mean(0, keepdim=True), x.max(0, keepdim=True).values], 1)
        h = self.mlp(torch.cat([x, context.expand(len(x), -1)], 1))
        return self.head(h).squeeze(1)

    def forward(self, phi: torch.Tensor) -> torch.Tensor:
        """Scores of one set (``(n, F)`` -> ``(n,)``)."""
        return phi @ self.prior.to(phi.dtype) + self.residual(phi)

    @torch.no_grad()
    def rank(self, phi: np.ndarray) -> np.ndarray:
        """The chooser's scorer: numpy features in, numpy scores out (the prior
        in float64, so that an untrained scorer breaks ties as its prior does)."""
        if len(phi) == 0:
            return np.zeros(0)
        learned = self.residual(torch.as_tensor(phi, dtype=torch.float32)).double().numpy()
        return phi @ self.prior.numpy() + learned


def save_scorer(path: str | Path, scorer: SetScorer, meta: dict) -> None:
    torch.save({"state": scorer.state_dict(), "hidden": scorer.hidden, "meta": meta}, path)


def load_scorer(path: str | Path) -> SetScorer:
    blob = torch.load(path, map_location="cpu", weights_only=False)
    scorer = SetScorer(int(blob["hidden"]))
    scorer.load_state_dict(blob["state"])
    return scorer.eval()
