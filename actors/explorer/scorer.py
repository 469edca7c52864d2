"""The learned score over a replan's candidates, and the explorer's file.

:class:`SetScorer` scores each candidate from its own features and the set's
(mean and max over the candidates, so that a score can depend on what else
there is to choose from), on top of a linear prior:

    score_i = phi_i @ prior + MLP([phi_i, mean_j phi_j, max_j phi_j] / scale)

The MLP's last layer starts at zero, so an untrained scorer ranks exactly as
its prior does (info-gain's rule, :func:`~.chooser.info_gain_weights`):
learning starts from the best classical planner, not from noise.

An explorer file (``torch.save`` of a dict, ``format`` :data:`EXPLORER_FORMAT`)
holds the scorer's weights, its sizes, the features it was trained on and the
chooser's configuration; :func:`load_explorer` refuses a file whose features
are not this version's.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import torch
from torch import nn

from curiosity_mapper.actors.explorer.chooser import FEATURES, info_gain_weights
from curiosity_mapper.common.errors import PolicyFileError, PolicyFileMissing
from curiosity_mapper.common.files import atomic_write

EXPLORER_FORMAT = "curiosity-mapper-explorer/1"
# typical magnitudes of FEATURES (metres to ~10, logs to ~5, the rest ~1)
FEATURE_SCALE = np.array([5.0, 10.0, 2.0, 10.0, 1.0, 1.0, 1.0, 10.0, 10.0, 1.0])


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


def save_explorer(path: str | Path, scorer: SetScorer, chooser_config, meta: dict) -> Path:
    """The scorer with its sizes, features and chooser configuration, atomically."""
    blob = {
        "format": EXPLORER_FORMAT,
        "scorer": scorer.state_dict(),
        "meta": {
            **meta,
            "kind": "explorer",
            "features": list(FEATURES),
            "hidden": scorer.hidden,
            "chooser": dataclasses.asdict(chooser_config),
        },
    }
    return atomic_write(path, lambda fh: torch.save(blob, fh))


@functools.lru_cache(maxsize=16)
def _torch_file(path: str, mtime_ns: int, size: int):
    """A torch file's content, or the exception reading it raised; read once
    per version of the file (evaluate, compare and the ROS 2 node all ask
    what a policy file is before they load it)."""
    try:
        return torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many kinds for a bad file
        return exc


def _read(path: Path):
    stat = path.stat()
    return _torch_file(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


def is_explorer_file(path: str | Path) -> bool:
    """Whether ``path`` is an explorer file (and not an Actor's policy file)."""
    path = Path(path)
    if not path.is_file():
        return False
    blob = _read(path)
    return isinstance(blob, dict) and blob.get("format") == EXPLORER_FORMAT


def load_explorer(path: str | Path) -> tuple[SetScorer, dict]:
    """The scorer and the file's meta (``chooser``: the chooser's settings)."""
    path = Path(path)
    if not path.is_file():
        raise PolicyFileMissing(f"explorer file not found: {path}")
    blob = _read(path)
    if isinstance(blob, Exception):
        raise PolicyFileError(f"{path}: not a curiosity-mapper explorer ({blob})") from blob
    if not isinstance(blob, dict) or blob.get("format") != EXPLORER_FORMAT:
        raise PolicyFileError(f"{path}: not a curiosity-mapper explorer file")
    meta = dict(blob["meta"])
    if meta.get("features") != list(FEATURES):
        raise PolicyFileError(
            f"{path}: trained on the features {meta.get('features')}, this version computes "
            f"{list(FEATURES)}"
        )
    scorer = SetScorer(int(meta["hidden"]))
    scorer.load_state_dict(blob["scorer"])
    scorer.eval()
    return scorer, meta
