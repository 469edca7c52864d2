"""A run folder's layout, shared by the learner (which writes it) and the
launcher (which starts runs in it): what marks a run already there, and how
a fresh run sets an old one aside instead of mixing with it."""

from __future__ import annotations

import csv
import functools
import subprocess
from importlib import metadata
from pathlib import Path

CHECKPOINTS = "checkpoints"  # the folder of ckpt_<updates>.pt files
PATTERN = "ckpt_*.pt"
EPISODES = "episodes.csv"  # one row per episode the learner received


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


def read_episodes(path: Path) -> list[dict]:
    """The rows of an ``episodes.csv`` (a run folder: its episodes.csv), typed."""
    path = Path(path)
    if path.is_dir():
        path = path / EPISODES
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k in ("completeness", "length_m", "return", "wall_s"):
            r[k] = float(r[k])
        for k in ("episode", "actions", "policy_version", "start", "env_steps"):
            r[k] = int(r[k])
        r["guided_actions"] = int(r.get("guided_actions") or 0)  # older files: none
        r["crashed"] = r["crashed"] in ("True", "true", "1")
    return rows


def episodes_done(run_dir: Path) -> int:
    """Episodes logged in a run folder (0: none yet)."""
    path = Path(run_dir) / EPISODES
    if not path.is_file():
        return 0
    with path.open(newline="") as fh:
        return sum(1 for _ in csv.DictReader(fh))


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """The installed distribution's version, plus the git commit when the code
    runs from a checkout (``0.3.0+g1a2b3c4``, ``.dirty`` with local changes),
    so that a file says which code made it."""
    try:
        version = metadata.version("curiosity-mapper")
    except metadata.PackageNotFoundError:
        version = "unknown"
    here = str(Path(__file__).resolve().parent)

    def git(*args: str) -> str:
        done = subprocess.run(
            ["git", "-C", here, *args], capture_output=True, text=True, timeout=5, check=True
        )
        return done.stdout.strip()

    try:
        commit = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version}+g{commit}{'.dirty' if dirty else ''}" if commit else version
