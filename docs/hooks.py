"""MkDocs hook: let mkdocstrings read the installed package layout statically.

The roles keep their top-level folders (``common/``, ``actors/``, ``learner/``,
``slam_service/``) and install as ``curiosity_mapper.*`` (pyproject.toml), a
layout a static reader cannot follow. Before the build this hook lays out
``build/docs-api/curiosity_mapper/`` as the installed package looks: links to
the application package's files plus one link per role folder. mkdocs.yml
points the Python handler's ``paths`` there. Nothing is imported.
"""

from __future__ import annotations

import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STAGE = ROOT / "build" / "docs-api"
ROLES = ("common", "actors", "learner", "slam_service")


def on_startup(**_: object) -> None:
    package = STAGE / "curiosity_mapper"
    shutil.rmtree(STAGE, ignore_errors=True)
    package.mkdir(parents=True)
    for entry in (ROOT / "curiosity_mapper").iterdir():
        if entry.name != "__pycache__":
            (package / entry.name).symlink_to(entry)
    for role in ROLES:
        (package / role).symlink_to(ROOT / role)
