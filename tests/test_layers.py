"""The architecture, checked: imports point one way, no module cycles, one
installed top-level package.

Layers (STYLE.md 12): ``common`` <- the roles (``actors``, ``learner``,
``slam_service``, each importing only ``common``) <- the application package
``curiosity_mapper`` (CLI, launchers, evaluation, benches, serving, monitor),
the only code that imports more than one role. Late (function-level) imports
count: a cycle that works only because one side imports late is still one.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "curiosity_mapper"
ROLES = ("actors", "learner", "slam_service")
FOLDERS = {"common": "common", **{r: r for r in ROLES}}  # subpackage -> repository folder


def modules() -> dict[str, Path]:
    """Every module of the installed package, by dotted name."""
    out = {}
    for sub, folder in FOLDERS.items():
        for f in (ROOT / folder).rglob("*.py"):
            rel = f.relative_to(ROOT / folder).with_suffix("").parts
            out[".".join((PACKAGE, sub, *rel)).removesuffix(".__init__")] = f
    for f in (ROOT / PACKAGE).rglob("*.py"):
        rel = f.relative_to(ROOT).with_suffix("").parts
        out[".".join(rel).removesuffix(".__init__")] = f
    return out


def imports_of(name: str, path: Path) -> list[tuple[int, str]]:
    """(line, imported module) for every import in the file, late ones included."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, *([base] if base else [])])
            found.append((node.lineno, base))
            found += [(node.lineno, f"{base}.{a.name}") for a in node.names]
    return found


def layer(module: str) -> str | None:
    """common, a role's name, app, or None for anything outside the package."""
    parts = module.split(".")
    if parts[0] != PACKAGE:
        return None
    if len(parts) > 1 and parts[1] in FOLDERS:
        return parts[1]
    return "app"


def graph() -> dict[str, set[str]]:
    mods = modules()
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        for _, target in imports_of(name, path):
            while target and target not in mods:  # "from pkg import name": the module is pkg
                target = target.rpartition(".")[0]
            if target and target != name:
                edges[name].add(target)
    return edges


def test_imports_point_one_way():
    bad = []
    mods = modules()
    for name, path in mods.items():
        mine = layer(name)
        for line, target in imports_of(name, path):
            theirs = layer(target)
            if theirs is None or theirs == mine or mine == "app" or theirs == "common":
                continue
            bad.append(f"{path.relative_to(ROOT)}:{line} {mine} -> {target}")
        for line, target in imports_of(name, path):
            if target.split(".")[0] in FOLDERS:  # the repository folder, not the package
                bad.append(
                    f"{path.relative_to(ROOT)}:{line} imports '{target}' outside the package"
                )
    assert not bad, "imports that go up or across:\n" + "\n".join(bad)


def test_no_module_imports_itself_back():
    edges = graph()
    cycles, state = [], {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = "open"
        for nxt in sorted(edges[node]):
            if state.get(nxt) == "open":
                cycles.append(" -> ".join(stack[stack.index(nxt) :] + [node, nxt]))
            elif nxt not in state:
                visit(nxt, [*stack, node] if stack else [node])
        state[node] = "done"

    for node in sorted(edges):
        if node not in state:
            visit(node, [])
    # A package importing its own submodules (its __init__) is not a cycle of layers.
    cycles = [
        c for c in cycles if not all(p.startswith(c.split(" -> ")[0]) for p in c.split(" -> "))
    ]
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_checker_sees_a_forbidden_import(tmp_path):
    """The rules above would catch a role importing another (not a vacuous pass)."""
    probe = tmp_path / "probe.py"
    probe.write_text(
        "from curiosity_mapper.learner.ddpg import DDPG\nimport curiosity_mapper.common\n"
    )
    targets = [t for _, t in imports_of("curiosity_mapper.actors.probe", probe)]
    assert layer("curiosity_mapper.actors.probe") == "actors"
    assert [layer(t) for t in targets] == ["learner", "learner", "common"]


@pytest.mark.integration
@pytest.mark.slow
def test_the_wheel_installs_one_top_level_package(tmp_path):
    # Built from a copy of the tracked tree: setuptools leaves build/ beside the source.
    tracked = (
        subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
        .stdout.decode()
        .split("\0")
    )
    src = tmp_path / "src"
    for rel in filter(None, tracked):
        if (ROOT / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, src / rel)
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path / "dist"),
            str(src),
        ],
        check=True,
        timeout=300,
    )
    (wheel,) = (tmp_path / "dist").glob("curiosity_mapper-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith((".dist-info", ".data"))}
    assert top == {PACKAGE}
    for sub in ("common", "actors", "learner", "slam_service", "cli", "bench"):
        assert f"{PACKAGE}/{sub}/__init__.py" in names
    assert f"{PACKAGE}/common/maps/env1.yaml" in names  # the built-in worlds ship too
    entry = (
        zipfile.ZipFile(wheel)
        .read(next(n for n in names if n.endswith("entry_points.txt")))
        .decode()
    )
    assert "curiosity-mapper = curiosity_mapper.cli:main" in entry
