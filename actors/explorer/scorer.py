"""The learned explorer's file: its region model, its rule and its chooser.

An explorer file (``torch.save`` of a dict, ``format`` :data:`EXPLORER_FORMAT`)
holds the :class:`~.region.RegionNet`'s weights, size and crop geometry, the rule's
settings (``decay``, ``threshold``, ``tour``, ``keep_m``, ``tiny``), the features it was trained
on, the chooser's configuration and whatever the training adds to ``meta``
(the configuration it was trained from, its data and its measurements).
:func:`load_explorer` refuses a file of another format or whose features or
rule keys are not this version's. Format 3 added the rule's ``tour`` and ``keep_m`` and a model that
does not see which goal is being driven to; format 2 files are refused.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import torch

from curiosity_mapper.actors.explorer.chooser import FEATURES
from curiosity_mapper.actors.explorer.region import CROPS, RegionNet, RegionRule
from curiosity_mapper.common.errors import PolicyFileError, PolicyFileMissing
from curiosity_mapper.common.files import atomic_write

EXPLORER_FORMAT = "curiosity-mapper-explorer/3"
RULE_KEYS = ("decay", "threshold", "tour", "keep_m", "tiny")


def save_explorer(path: str | Path, net: RegionNet, rule: dict, chooser_config, meta: dict) -> Path:
    """The model with its rule, features and chooser configuration, atomically."""
    if set(rule) != set(RULE_KEYS):
        raise ValueError(f"rule: expected the keys {RULE_KEYS}, got {sorted(rule)}")
    blob = {
        "format": EXPLORER_FORMAT,
        "region": net.state_dict(),
        "meta": {
            **meta,
            "kind": "explorer",
            "features": list(FEATURES),
            "hidden": net.hidden,
            "crops": list(net.geometry),
            "rule": {k: int(rule[k]) if k == "tour" else float(rule[k]) for k in RULE_KEYS},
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
    return isinstance(blob, dict) and str(blob.get("format", "")).startswith(
        "curiosity-mapper-explorer/"
    )


def load_explorer(path: str | Path) -> tuple[RegionRule, dict]:
    """The file's rule (its model loaded, in eval mode) and its meta
    (``chooser``: the chooser's settings)."""
    path = Path(path)
    if not path.is_file():
        raise PolicyFileMissing(f"explorer file not found: {path}")
    blob = _read(path)
    if isinstance(blob, Exception):
        raise PolicyFileError(f"{path}: not a curiosity-mapper explorer ({blob})") from blob
    if not isinstance(blob, dict) or not str(blob.get("format", "")).startswith(
        "curiosity-mapper-explorer/"
    ):
        raise PolicyFileError(f"{path}: not a curiosity-mapper explorer file")
    if blob["format"] != EXPLORER_FORMAT:
        raise PolicyFileError(
            f"{path}: explorer format {blob['format']}, this version reads {EXPLORER_FORMAT} "
            "(train it again: curiosity-mapper train-explorer --config explorer)"
        )
    meta = dict(blob["meta"])
    if meta.get("features") != list(FEATURES):
        raise PolicyFileError(
            f"{path}: trained on the features {meta.get('features')}, this version computes "
            f"{list(FEATURES)}"
        )
    rule = meta.get("rule")
    if not isinstance(rule, dict) or set(rule) != set(RULE_KEYS):
        got = sorted(rule) if isinstance(rule, dict) else rule
        raise PolicyFileError(
            f"{path}: its rule has {got}, this version reads {list(RULE_KEYS)} "
            "(train it again: curiosity-mapper train-explorer --config explorer)"
        )
    # files from before the merged grid have no "crops": the 5 cm grid's
    net = RegionNet(int(meta["hidden"]), tuple(meta.get("crops", CROPS[1])))
    net.load_state_dict(blob["region"])
    net.eval()
    return RegionRule(
        net, rule["decay"], rule["threshold"], int(rule["tour"]), rule["keep_m"]
    ), meta
