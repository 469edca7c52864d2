"""The policy network (the paper's actor, section 4.3) and the policy file.

One place for what actors, evaluation, serving and the learner all need:
the network, rebuilding it from a state dict or a file, the greedy forward
pass, and the policy file format. The network divides the raw observation by
the spec's scale vector, stored with the weights, so a file is self-contained.

Actor: 3 x 512 ReLU, outputs a sigmoid (forward speed) and a tanh (turn rate).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from curiosity_mapper.common.errors import PolicyFileError, PolicyFileMissing
from curiosity_mapper.common.files import atomic_write
from curiosity_mapper.common.interfaces import Policy
from curiosity_mapper.common.spec import EnvironmentSpec

POLICY_FORMAT = "curiosity-mapper/policy/v1"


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


@torch.no_grad()
def greedy_action(actor: nn.Module, obs: np.ndarray) -> np.ndarray:
    """The network's action for one observation, without exploration: (2,)."""
    return actor(torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()


def actor_from_state(state: dict[str, np.ndarray]) -> Actor:
    """Rebuild the network from the shapes in a state dict."""
    obs_dim = state["body.0.weight"].shape[1]
    hidden = state["body.0.weight"].shape[0]
    layers = sum(1 for k in state if k.startswith("body.") and k.endswith(".weight"))
    actor = Actor(obs_dim, hidden, layers, state["obs_scale"])
    actor.load_state_dict({k: torch.as_tensor(np.array(v)) for k, v in state.items()})
    actor.eval()
    return actor


class LocalPolicy(Policy):
    """A versioned copy of the actor network, run on the CPU."""

    def __init__(self) -> None:
        self.actor: Actor | None = None
        self.version = -1
        self.learner_updates = 0

    def load(self, version: int, updates: int, state: dict[str, np.ndarray]) -> None:
        if self.actor is None:
            self.actor = actor_from_state(state)
        else:
            self.actor.load_state_dict({k: torch.as_tensor(np.array(v)) for k, v in state.items()})
        self.version, self.learner_updates = version, updates

    @property
    def obs_dim(self) -> int:
        return int(self.actor.obs_scale.shape[0])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return greedy_action(self.actor, obs)


def policy_meta(spec: EnvironmentSpec, hidden: int, layers: int) -> dict:
    """What a policy file says about itself beside the weights."""
    return {
        "format": POLICY_FORMAT,
        "obs_dim": spec.obs_dim,
        "hidden": hidden,
        "layers": layers,
        "obs_scale": spec.scale().tolist(),
        "beams": spec.beams,
        "frontier_sectors": spec.frontier_sectors,
        "frontier_field": spec.frontier_field,
        "spec": spec.to_dict(),
        "observation_layout": spec.layout(),
        "action": spec.action(),
    }


def save_policy(path: str | Path, actor: Actor, meta: dict) -> Path:
    """Actor weights + what is needed to rebuild it, written atomically."""
    blob = {"format": POLICY_FORMAT, "actor": actor.state_dict(), "meta": meta}
    return atomic_write(path, lambda fh: torch.save(blob, fh))


def load_policy(path: str | Path) -> tuple[Actor, dict]:
    """An Actor from a policy file or a training checkpoint; ``meta`` holds its
    ``spec`` (an :class:`EnvironmentSpec` dict) and ``policy_version``."""
    path = Path(path)
    if not path.is_file():
        raise PolicyFileMissing(f"policy file not found: {path}")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many kinds for a bad file
        raise PolicyFileError(
            f"{path}: not a curiosity-mapper policy or checkpoint ({exc})"
        ) from exc
    if not isinstance(blob, dict) or "meta" not in blob:
        raise PolicyFileError(f"{path}: not a curiosity-mapper policy or checkpoint")
    meta = dict(blob["meta"])
    if "policy_version" not in meta:  # the version that was trained, when the file knows it
        counters = blob.get("counters") or {}
        meta["policy_version"] = int(
            counters.get("version", (meta.get("trained") or {}).get("policy_version", 0))
        )
    spec = EnvironmentSpec.from_meta(meta)
    if spec.obs_dim != int(meta["obs_dim"]):
        raise PolicyFileError(
            f"{path}: its spec ({spec.describe()}) does not fit its network "
            f"({meta['obs_dim']} inputs)"
        )
    meta["spec"] = spec.to_dict()
    meta.setdefault("observation_layout", spec.layout())
    actor = Actor(meta["obs_dim"], meta["hidden"], meta["layers"], np.asarray(meta["obs_scale"]))
    actor.load_state_dict(blob["actor"])
    actor.eval()
    return actor, meta
