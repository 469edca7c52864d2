"""Checkpoints: temp file + os.replace, zero-padded update counts, rotated,
the config beside them, resumable.

A checkpoint also holds ``actor`` and ``meta`` at its top level, the same keys
as a policy file, so anything that loads a policy loads a checkpoint too.
"""

from __future__ import annotations

import json
import logging
import os
import signal
from pathlib import Path

import torch

from curiosity_mapper.common.files import atomic_write, atomic_write_text
from curiosity_mapper.common.runs import CHECKPOINTS, PATTERN

log = logging.getLogger("checkpoint")
PUBLISHED = "published_version.json"
# A fault hook for the kill tests: CURIOSITY_MAPPER_FAULT=kill-in-checkpoint
# kills the process with SIGKILL after the checkpoint's bytes are written to
# its temp file and before it is renamed into place.
FAULT = "CURIOSITY_MAPPER_FAULT"


def fault_point(name: str) -> None:
    """SIGKILL this process here when the fault hook names ``name``."""
    if os.environ.get(FAULT) == name:
        log.warning("fault hook %s: killing this process with SIGKILL", name)
        os.kill(os.getpid(), signal.SIGKILL)


def _save_then_fault(state: dict):
    def write(fh) -> None:
        torch.save(state, fh)
        fh.flush()
        fault_point("kill-in-checkpoint")

    return write


def checkpoint_dir(out: Path) -> Path:
    return Path(out) / CHECKPOINTS


def save_checkpoint(out: Path, updates: int, state: dict, config: dict, keep: int = 3) -> Path:
    """Write ckpt_<updates>.pt atomically, keep the newest ``keep``."""
    folder = checkpoint_dir(out)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"ckpt_{updates:010d}.pt"
    atomic_write(path, _save_then_fault(state))
    atomic_write_text(folder / "config.json", json.dumps(config, indent=2))
    for old in sorted(folder.glob(PATTERN))[:-keep]:
        old.unlink(missing_ok=True)
    return path


def save_published(out: Path, version: int) -> None:
    """Record, before it goes out, the newest policy version this run has
    published (or answered a weights query with). A checkpoint lags its
    learner, so after a kill the one resumed from can hold an older version
    than the actors already run; the resumed learner numbers its weights past
    this mark, and a version never names two sets of weights."""
    atomic_write_text(checkpoint_dir(out) / PUBLISHED, json.dumps({"version": int(version)}))


def load_published(out: Path) -> int:
    """The newest version :func:`save_published` recorded (0: none, or unreadable)."""
    try:
        return int(json.loads((checkpoint_dir(out) / PUBLISHED).read_text())["version"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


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
