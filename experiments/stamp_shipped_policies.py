"""Write their configuration into the three shipped policy files.

They were trained before files carried the configuration that made them.
Each one's run recorded every role's command line (``launches.jsonl``); this
script checks that the named configuration resolves to exactly those
command lines (ports and paths aside, as ``tests/test_configs.py`` does) and
only then embeds the resolved configuration, the commit that trained it and
the launch record it was checked against. The weights are not touched.

    python experiments/stamp_shipped_policies.py
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import torch

from curiosity_mapper.cli.roles import parse_role
from curiosity_mapper.common.config import to_dict
from curiosity_mapper.common.files import atomic_write
from curiosity_mapper.launch import prepared, role_argvs
from curiosity_mapper.run_config import as_dict, as_toml, resolve

ROOT = Path(__file__).resolve().parents[1]
# file -> (configuration, launch record or None, the commit that trained it)
SHIPPED = {
    "curiosity_env1.pt": ("paper", None, "0.1.0 (shipped in 09f9dce)"),
    "curiosity_general.pt": (
        "general-curiosity",
        "results/general/run17/s1/launches.jsonl",
        "0.2.0+gfc62166",
    ),
    "oracle_general.pt": (
        "general-oracle",
        "results/general/run21/s0/launches.jsonl",
        "0.2.0+g5296373",
    ),
}
PATHS = {"learner": ("out",), "actor": ("report",)}  # what differs with the folder, not the run


def launched_configs(argv: dict[str, list[str]]) -> dict[str, dict]:
    """Every role's config, as the current parser reads its command line."""
    out = {}
    for name, line in argv.items():
        if name == "router":
            continue
        cfg = to_dict(parse_role(line[0], line[1:])[0])
        for key in PATHS.get(line[0], ()):
            cfg.pop(key)
        out[name] = cfg
    return out


def resolved_launch(name: str) -> dict[str, list[str]]:
    """The command lines ``train --config NAME`` starts its roles with."""
    cfg = prepared(resolve(name))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "config.toml"
        path.write_text(as_toml(cfg))
        return launched_configs(role_argvs(cfg, path, []))


def main() -> None:
    for file, (name, record, commit) in SHIPPED.items():
        path = ROOT / "results" / "policies" / file
        if record:
            first = json.loads((ROOT / record).read_text().splitlines()[0])
            if launched_configs(first["argv"]) != resolved_launch(name):
                raise SystemExit(f"{name} does not resolve to what made {file} ({record})")
        blob = torch.load(path, map_location="cpu", weights_only=False)
        blob["meta"]["config"] = as_dict(resolve(name))
        blob["meta"]["code_version"] = commit
        blob["meta"]["stamped_from"] = record or "the paper run's command line in the docs"
        trained = blob["meta"].get("trained") or {}
        if "updates" not in blob["meta"] and "checkpoint" in trained:  # ckpt_<updates>.pt
            blob["meta"]["updates"] = int(Path(trained["checkpoint"]).stem.split("_")[1])
        atomic_write(path, lambda fh, blob=blob: torch.save(blob, fh))
        print(f"{file}: {name} ({commit})")


if __name__ == "__main__":
    main()
