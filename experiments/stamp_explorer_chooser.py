"""Write the ``[chooser]`` section of ``explorer-rbpf`` into the explorer files
trained from it before the section existed (the shipped file and its seeds).

The section sets only the chooser of the saved file (its endgame,
``sweep``): the collection drives info-gain's rule and the fit never reads
it, so a file trained today from the configuration has the same model and
rule as these, and the chooser written here. The script checks that the
configuration's data, model and rule sections are the file's, then sets
``meta.chooser`` and ``meta.train_config.chooser`` and records the stamp
(``meta.stamped``). The weights are not touched. The file's ``validation``
stays what train-explorer measured, before the endgame.

    python experiments/stamp_explorer_chooser.py results/policies/explorer.pt \\
        results/explorer/seeds/*.pt
"""

from __future__ import annotations

import sys
from dataclasses import asdict

import torch

from curiosity_mapper.common.config import to_dict
from curiosity_mapper.common.files import atomic_write
from curiosity_mapper.explorer_train import resolve

CONFIG = "explorer-rbpf"


def stamp(path: str) -> None:
    blob = torch.load(path, map_location="cpu", weights_only=False)
    meta = blob["meta"]
    if meta.get("config") != CONFIG:
        raise SystemExit(f"{path}: trained from {meta.get('config')!r}, not {CONFIG}")
    seed = meta["train_config"]["run"]["seed"]
    cfg, _ = resolve(CONFIG, [f"run.seed={seed}"])
    named = to_dict(cfg)
    for section in ("data", "model", "rule"):
        if meta["train_config"][section] != named[section]:
            raise SystemExit(f"{path}: its [{section}] is not {CONFIG}'s today")
    chooser = asdict(cfg.chooser)
    meta["chooser"].update(chooser)
    meta["train_config"]["chooser"] = named["chooser"]
    meta["stamped"] = {
        "chooser": chooser,
        "by": "experiments/stamp_explorer_chooser.py",
        "why": "the [chooser] section came after the training; the collection and the fit "
        "never read it",
    }
    atomic_write(path, lambda fh: torch.save(blob, fh))
    print(f"{path}: chooser {chooser}")


if __name__ == "__main__":
    for name in sys.argv[1:]:
        stamp(name)
