"""A run folder's layout, shared by the learner (which writes it) and the
launcher (which starts runs in it): what marks a run already there, and how
a fresh run sets an old one aside instead of mixing with it."""

from __future__ import annotations

from pathlib import Path

CHECKPOINTS = "checkpoints"  # the folder of ckpt_<updates>.pt files
PATTERN = "ckpt_*.pt"


def run_on_record(out: Path) -> list[str]:
    """What in ``out`` belongs to a run already (empty: a fresh folder)."""
    out = Path(out)
    found = []
    episodes = out / "episodes.csv"
    if episodes.is_file() and episodes.stat().st_size > 0:
        found.append("episodes.csv")
    found += [f"{CHECKPOINTS}/{p.name}" for p in sorted((out / CHECKPOINTS).glob(PATTERN))]
    return found


def set_aside(out: Path, stamp: str) -> Path | None:
    """Move everything in ``out`` (but earlier set-asides) to
    ``out/previous/<stamp>/``, so a fresh run there starts clean and the
    old one is kept; None if there was nothing to move."""
    out = Path(out)
    entries = [p for p in out.iterdir() if p.name != "previous"] if out.is_dir() else []
    if not entries:
        return None
    dest = out / "previous" / stamp
    dest.mkdir(parents=True, exist_ok=False)
    for p in entries:
        p.rename(dest / p.name)
    return dest
