"""The shipped explorer's rule with P(open) from several seeds' models at once
(their mean logit), against the file alone and info-gain, under the compare
protocol (the experiment log's "three seeds' models as one", dropped).

The ensemble is not a file format: this script swaps the model of one
explorer file for the ensemble in this process and runs ``compare`` here
(``workers`` 1; the spawned workers would load the file as it is). The
ensemble's file is a copy of the first with a note in its meta, so that its
cache key differs from the file's.

    python experiments/seed_ensemble.py --worlds flat:validation:100 --out runs/ensemble \\
        results/policies/explorer.pt results/explorer/seeds/explorer_s*.pt
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from torch import nn

import curiosity_mapper.actors.explorer as explorer
from curiosity_mapper.actors.explorer.region import RegionNet
from curiosity_mapper.compare import Protocol, compare


class MeanLogit(RegionNet):
    """The mean logit of ``nets`` (their crops' geometry must be one)."""

    def __init__(self, nets: list[RegionNet]) -> None:
        nn.Module.__init__(self)
        if len({n.geometry for n in nets}) != 1:
            raise SystemExit("the models cut their crops differently")
        self.members = nn.ModuleList(nets)
        self.geometry, self.hidden = nets[0].geometry, nets[0].hidden

    def forward(self, fine, coarse, phi):
        return torch.stack([m(fine, coarse, phi) for m in self.members]).mean(0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("shipped", type=Path, help="the explorer file whose rule is kept")
    p.add_argument("members", type=Path, nargs="+", help="explorer files whose models average")
    p.add_argument("--worlds", default="flat:validation:100")
    p.add_argument("--out", type=Path, default=Path("runs/ensemble"))
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    ensemble = args.out / "ensemble.pt"
    blob = torch.load(args.shipped, map_location="cpu", weights_only=False)
    blob["meta"]["experiment"] = "mean logit of " + ", ".join(str(m) for m in args.members)
    torch.save(blob, ensemble)
    nets = [explorer.load_explorer(m)[0].net for m in args.members]
    load = explorer.load_explorer

    def load_with_ensemble(path):
        rule, meta = load(path)
        if Path(path).resolve() == ensemble.resolve():
            rule.net = MeanLogit(nets).eval()
        return rule, meta

    explorer.load_explorer = load_with_ensemble  # what explorer_policy calls
    policies = ["info-gain", str(args.shipped), str(ensemble)]
    protocol = Protocol(poses="rbpf")
    doc = compare(policies, args.worlds, 1, 1, protocol, 1, None, args.out, tours=False)
    print(Path(doc["files"]["markdown"]).read_text(), end="")


if __name__ == "__main__":
    main()
