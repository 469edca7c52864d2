"""The paper's networks (section 4.3) and the policy file format.

Actor: 3 x 512 ReLU, outputs a sigmoid (forward speed) and a tanh (turn rate).
Critic: the state into layer 1, the action concatenated into layer 2, 3 x 512
ReLU, a linear scalar. Both scale the raw Eq. 8 observation by a fixed vector
stored with the weights, so a policy file is self-contained.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import torch
from torch import nn

POLICY_FORMAT = "curiosity-mapper/policy/v1"


RANGE_SCALE = 3.0  # metres: LiDAR readings enter the networks as r / 3


def observation_scale(
    beams: int, max_range: float, pose_scale: float = 10.0, novelty_sectors: int = 0
) -> np.ndarray:
    """Per-entry divisor for Eq. 8.

    Ranges are divided by 3 m, not by the 10 m maximum: the difference that
    decides a crash (0.2 m vs 0.5 m to a wall) is then 0.1 of input, not 0.03,
    and readings far beyond anything that matters for steering (up to 10 m)
    stay below 3.4. ``max_range`` is kept for the layout's documentation. The
    novelty sectors are already in [0, 1]."""
    del max_range
    return np.concatenate(
        [np.full(beams, RANGE_SCALE), [pose_scale, pose_scale, np.pi], [1.0, 1.0], [1.0, 1.0],
         np.ones(novelty_sectors)]
    ).astype(np.float32)  # fmt: skip


def observation_layout(beams: int, novelty_sectors: int = 0) -> list[dict]:
    """Names of the observation's slices (for people and for serving)."""
    extra = [{"name": "novelty_sectors", "start": beams + 7, "size": novelty_sectors}]
    return [
        {"name": "ranges", "start": 0, "size": beams},
        {"name": "pose_estimate", "start": beams, "size": 3},
        {"name": "previous_action", "start": beams + 3, "size": 2},
        {"name": "remaining_map_fraction", "start": beams + 5, "size": 1},
        {"name": "actions_left_fraction", "start": beams + 6, "size": 1},
    ] + (extra if novelty_sectors else [])


class Actor(nn.Module):
    def __init__(self, obs_dim: int, hidden: int, layers: int, obs_scale: np.ndarray) -> None:
        super().__init__()
        self.register_buffer("obs_scale", torch.as_tensor(obs_scale, dtype=torch.float32))
        dims = [obs_dim] + [hidden] * layers
        body = []
        for a, b in zip(dims[:-1], dims[1:], strict=True):
            body += [nn.Linear(a, b), nn.ReLU()]
        self.body = nn.Sequential(*body)
        self.head = nn.Linear(hidden, 2)

    def pre_activation(self, obs: torch.Tensor) -> torch.Tensor:
        """The two outputs before the sigmoid / tanh."""
        return self.head(self.body(obs / self.obs_scale))

    @staticmethod
    def squash(z: torch.Tensor) -> torch.Tensor:
        return torch.stack([torch.sigmoid(z[..., 0]), torch.tanh(z[..., 1])], dim=-1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.squash(self.pre_activation(obs))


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


def save_policy(path: str | Path, actor: Actor, meta: dict) -> Path:
    """Actor weights + what is needed to rebuild it, written atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {"format": POLICY_FORMAT, "actor": actor.state_dict(), "meta": meta}
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    os.close(fd)
    torch.save(blob, tmp)
    os.replace(tmp, path)
    return path


def load_policy(path: str | Path) -> tuple[Actor, dict]:
    """An Actor from a policy file or a training checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file not found: {path}")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many kinds for a bad file
        raise ValueError(f"{path}: not a curiosity-mapper policy or checkpoint ({exc})") from exc
    if not isinstance(blob, dict) or "meta" not in blob:
        raise ValueError(f"{path}: not a curiosity-mapper policy or checkpoint")
    meta = dict(blob["meta"])
    if "policy_version" not in meta:  # the version that was trained, when the file knows it
        counters = blob.get("counters") or {}
        meta["policy_version"] = int(
            counters.get("version", (meta.get("trained") or {}).get("policy_version", 0))
        )
    actor = Actor(meta["obs_dim"], meta["hidden"], meta["layers"], np.asarray(meta["obs_scale"]))
    actor.load_state_dict(blob["actor"])
    actor.eval()
    return actor, meta
