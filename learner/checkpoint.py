"""Checkpoints: temp file + os.replace, zero-padded update counts, rotated,
the config beside them, resumable.

A checkpoint also holds ``actor`` and ``meta`` at its top level, the same keys
as a policy file, so anything that loads a policy loads a checkpoint too.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from pathlib import Path

import torch

from common.runs import CHECKPOINTS, PATTERN

log = logging.getLogger("checkpoint")


def checkpoint_dir(out: Path) -> Path:
    return Path(out) / CHECKPOINTS


def _atomic_write(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_checkpoint(out: Path, updates: int, state: dict, config: dict, keep: int = 3) -> Path:
    """Write ckpt_<updates>.pt atomically, keep the newest ``keep``."""
    folder = checkpoint_dir(out)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"ckpt_{updates:010d}.pt"
    _atomic_write(path, lambda tmp: torch.save(state, tmp))
    _atomic_write(folder / "config.json",
                  lambda tmp: Path(tmp).write_text(json.dumps(config, indent=2)))  # fmt: skip
    for old in sorted(folder.glob(PATTERN))[:-keep]:
        old.unlink(missing_ok=True)
    return path


def checkpoint_episodes(out: Path) -> int | None:
    """The episodes the newest readable checkpoint has learned from (None:
    no checkpoint)."""
    found = load_latest(out)
    return None if found is None else int(found[0]["counters"]["episodes"])


def latest_checkpoint(out: Path) -> Path | None:
    found = sorted(checkpoint_dir(out).glob(PATTERN))
    return found[-1] if found else None


def load_latest(out: Path) -> tuple[dict, Path] | None:
    """The newest readable checkpoint (a damaged newest one is skipped, loudly)."""
    for path in reversed(sorted(checkpoint_dir(out).glob(PATTERN))):
        try:
            return torch.load(path, map_location="cpu", weights_only=False), path
        except Exception as exc:  # a torn or foreign file
            log.warning("skipping unreadable checkpoint %s: %s", path, exc)
    return None
