"""Do tours that count what their stops see, or that end near the robot,
beat the shortest one?

The shipped explorer drives the first node of the shortest open tour over
the eight nearest frontiers it judges open, visiting every node. Two
probes change the tour (``docs/experiment-log.md``, "a tour that counts
what its stops see"); both measured no better and are not in the product:

- ``--cover M``: a scan from one node's goal may look straight into another's
  frontier. Node j counts as covered by node i when j's goal lies within
  ``M`` metres of i's with every cell of the line between them seen and
  free; the tour is the shortest open path after which every node was
  visited or covered (exact over subsets).
- ``--beta B``: the open tour leaves the farthest node for last, and the
  frontiers that open up meanwhile bring the robot back past the others.
  The tour's length gets ``B`` x the robot's path to its last node added: 1
  is a tour that returns to where the robot stands.
- ``--end-gain G``: what lies behind a node is explored when the robot gets
  there, and it comes back from it unless the node is the tour's last. The
  tour's length gets ``G`` x sqrt(the last node's gain, m2) taken off, so
  that it ends where the most is left to see.

0 for all three is the shipped tour. The rule is not in the file format: this
script swaps the rule of a copy of the explorer file (the variant in its
meta, so that its cache key differs) in this process and runs ``compare``
here (``workers`` 1; spawned workers would load the file as it is):

    python experiments/tour_variants.py --cover 2,4 --worlds flat:validation:100 --out runs/tours
    python experiments/tour_variants.py --beta 0.5,1 --worlds flat:validation:100 --out runs/tours
    python experiments/tour_variants.py --end-gain 0.25,0.5,1 --out runs/tours
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numba as nb
import numpy as np
import torch

import curiosity_mapper.actors.explorer as explorer
from curiosity_mapper.actors.explorer import region
from curiosity_mapper.actors.explorer.chooser import FEATURES, GAIN_FLOOR
from curiosity_mapper.compare import Protocol, compare


@nb.njit(cache=True)
def sight_cover(free, ys, xs, reach):
    """``(n,)`` int64 bitmasks; bit j of entry i: goal j lies within ``reach``
    cells of goal i and every cell of the straight line between them is ``free``."""
    n = ys.shape[0]
    out = np.zeros(n, np.int64)
    for i in range(n):
        for j in range(n):
            dy, dx = ys[j] - ys[i], xs[j] - xs[i]
            if i == j or dy * dy + dx * dx > reach * reach:
                continue
            steps = max(abs(dy), abs(dx))
            seen = True
            for s in range(1, steps):
                if not free[ys[i] + int(round(dy * s / steps)), xs[i] + int(round(dx * s / steps))]:
                    seen = False
                    break
            if seen:
                out[i] |= 1 << j
    return out


@nb.njit(cache=True)
def covering_open_tour(metres, cover, beta, bonus):
    """The visiting order of the shortest open path from node 0 after which
    every node 1..n-1 was visited or covered (``cover[k]``: the nodes, as bits
    0..n-2, that visiting node k + 1 covers), its length plus ``beta`` x
    ``metres[0, last]`` less ``bonus[last - 1]``. No cover, ``beta`` 0 and
    no bonus: the shortest open tour."""
    m = metres.shape[0] - 1
    if m <= 0:
        return np.empty(0, np.int64)
    full = (1 << m) - 1
    best = np.full((1 << m, m), np.inf)
    back = np.full((1 << m, m), -1, np.int64)
    came = np.full((1 << m, m), -1, np.int64)  # the mask before the step
    for j in range(m):
        best[(1 << j) | cover[j], j] = min(best[(1 << j) | cover[j], j], metres[0, j + 1])
    for mask in range(1, full + 1):
        for j in range(m):
            d = best[mask, j]
            if d == np.inf:
                continue
            for k in range(m):
                nxt = mask | (1 << k) | cover[k]
                if nxt == mask:  # nothing new: visited, or covered and covering no more
                    continue
                if d + metres[j + 1, k + 1] < best[nxt, k]:
                    best[nxt, k] = d + metres[j + 1, k + 1]
                    back[nxt, k], came[nxt, k] = j, mask
    last = 0
    for j in range(1, m):
        end_j = best[full, j] + beta * metres[0, j + 1] - bonus[j]
        if end_j < best[full, last] + beta * metres[0, last + 1] - bonus[last]:
            last = j
    order = []
    mask = full
    while last >= 0:
        order.append(last + 1)
        mask, last = came[mask, last], back[mask, last]
    return np.array(order[::-1], np.int64)


class TourRule(region.RegionRule):
    """The shipped rule with :func:`covering_open_tour` for its tour."""

    def __init__(
        self, rule: region.RegionRule, cover_m: float, beta: float, end_gain: float
    ) -> None:
        super().__init__(rule.net, rule.decay, rule.threshold, rule.tour, rule.keep_m)
        self.cover_m, self.beta, self.end_gain = cover_m, beta, end_gain

    def _tour(self, codes, phi, view, goals, path):
        nodes = self._nodes(codes, phi, goals, path)
        out = region.LAST - path
        if not nodes:
            return out
        cells = np.array([goals[i] for i in nodes], np.int64).reshape(-1, 2)
        metres = np.zeros((len(nodes) + 1, len(nodes) + 1))
        metres[0, 1:] = path[nodes]
        metres[1:, 1:] = region.pair_cells(view.cost, cells[:, 0], cells[:, 1]) * view.resolution
        metres[~np.isfinite(metres)] = 1e6
        cover = sight_cover(
            view.known & ~view.walls, cells[:, 0], cells[:, 1], self.cover_m / view.resolution
        )
        gain = np.exp(phi[nodes, FEATURES.index("log_gain")]) - GAIN_FLOOR  # m2
        bonus = self.end_gain * np.sqrt(np.maximum(gain, 0.0))
        best = covering_open_tour(metres, cover, self.beta, bonus)
        current = [a for a, i in enumerate(nodes, 1) if phi[i, region.CURRENT] > 0.5]
        if self.keep_m > 0 and current and best[0] != current[0]:
            forced = metres.copy()
            forced[0, 1:] = 1e9
            forced[0, current[0]] = metres[0, current[0]]
            kept = covering_open_tour(forced, cover, self.beta, bonus)
            if region._length(metres, kept) <= region._length(metres, best) + self.keep_m:
                best = kept
        for rank, node in enumerate(best):
            out[nodes[node - 1]] = -float(rank)
        return out

    def _nodes(self, codes, phi, goals, path) -> list[int]:
        order = np.argsort(path, kind="stable")
        p = self._ask(codes, phi, goals, order, 2 * self.tour, self.tour)
        return [i for i in order if p[i] >= self.threshold][: self.tour]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--explorer", type=Path, default=Path("results/policies/explorer.pt"))
    p.add_argument("--cover", default="", help="comma-separated cover_m values, m")
    p.add_argument("--beta", default="", help="comma-separated weights of the way back")
    p.add_argument("--end-gain", default="", help="comma-separated weights of the end's gain")
    p.add_argument("--worlds", default="flat:validation:100")
    p.add_argument("--out", type=Path, default=Path("runs/tours"))
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    blob = torch.load(args.explorer, map_location="cpu", weights_only=False)

    def values(text: str) -> list[float]:
        return [float(v) for v in text.split(",") if v]

    wanted = [(f"cover{v:g}", (v, 0.0, 0.0)) for v in values(args.cover)]
    wanted += [(f"return{v:g}", (0.0, v, 0.0)) for v in values(args.beta)]
    wanted += [(f"end{v:g}", (0.0, 0.0, v)) for v in values(args.end_gain)]
    if not wanted:
        raise SystemExit("give --cover, --beta or --end-gain values")
    variants = {}
    for name, variant in wanted:
        path = args.out / f"{name}.pt"
        blob["meta"]["experiment"] = "cover_m {:g}, beta {:g}, end_gain {:g}".format(*variant)
        torch.save(blob, path)
        variants[path.resolve()] = variant
    load = explorer.load_explorer

    def load_with_cover(path):
        rule, meta = load(path)
        variant = variants.get(Path(path).resolve())
        return (rule if variant is None else TourRule(rule, *variant)), meta

    explorer.load_explorer = load_with_cover  # what explorer_policy calls
    policies = ["info-gain", str(args.explorer), *(str(v) for v in variants)]
    protocol = Protocol(poses="rbpf")
    doc = compare(policies, args.worlds, 1, 1, protocol, 1, None, args.out, tours=False)
    print(Path(doc["files"]["markdown"]).read_text(), end="")


if __name__ == "__main__":
    main()
