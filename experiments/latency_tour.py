"""Does a tour that reaches the big frontiers sooner beat the shortest one?

The shipped explorer drives the first node of the shortest open tour over
the eight nearest frontiers it judges open. The path to 95 % counts how
soon area comes in, not how long the whole tour is: a tour that visits the
frontiers with more unseen area behind them first may reach 95 % sooner
along a longer whole. This probe orders the same nodes by a blend of the
two, solved exactly over subsets (Held and Karp's programme with the
remaining weight in each step's price):

    cost = sum over the tour's legs of  metres x (alpha W + (1 - alpha) x weight not yet visited)

``alpha`` 1 is the shipped shortest open tour; 0 the weighted latency (each
node's weight times the path at which it is reached). A node's weight is
its gain (the m2 of unknown a scan from it would see) or 1 (``--weight one``).
``--betas`` adds beta x W x the metres from the tour's last node to the
nearest candidate left out of it (a tour that ends near the rest).
Measured no better (``docs/experiment-log.md``); not part of the product.
Known poses, validation flats, start 0, a 0.95 goal, paired against the
shipped rule and info-gain:

    python experiments/latency_tour.py --first 100 --flats 100 --alphas 1,0.5,0 --jobs 2
    python experiments/latency_tour.py --alphas 1 --betas 0.5,1 --weight one --jobs 2
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numba as nb
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episodes import paired_geomean, probe_arguments, probe_run  # noqa: E402

from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.explorer import ROBOT_FIELDS, load_explorer, make_chooser  # noqa: E402
from curiosity_mapper.actors.explorer.chooser import FEATURES, GAIN_FLOOR  # noqa: E402
from curiosity_mapper.actors.explorer.region import RegionRule  # noqa: E402
from curiosity_mapper.actors.planners import make_planner  # noqa: E402
from curiosity_mapper.wiring import make_env  # noqa: E402

MARK = 0.95
MODEL = "results/policies/explorer.pt"


@nb.njit(cache=True)
def blended_tour(metres, weight, alpha, exit_m, beta):
    """The order of nodes 1..n-1 from node 0 minimising the blended cost plus
    ``beta`` x the metres from the last node on to the nearest frontier
    outside the tour (``exit_m[i]`` for node i + 1; exact, over subsets);
    ``weight[i]`` for node i + 1."""
    m = metres.shape[0] - 1
    order = np.empty(max(m, 0), np.int64)
    if m <= 0:
        return order
    total = weight.sum()
    full = (1 << m) - 1
    left = np.empty(1 << m)
    for mask in range(1 << m):
        s = 0.0
        for j in range(m):
            if (mask >> j) & 1:
                s += weight[j]
        left[mask] = total - s
    best = np.full((1 << m, m), np.inf)
    back = np.full((1 << m, m), -1, np.int64)
    for j in range(m):
        best[1 << j, j] = metres[0, j + 1] * total
    for mask in range(1, full + 1):
        price = alpha * total + (1.0 - alpha) * left[mask]
        for j in range(m):
            d = best[mask, j]
            if d == np.inf or not (mask >> j) & 1:
                continue
            for k in range(m):
                if (mask >> k) & 1:
                    continue
                nd = d + metres[j + 1, k + 1] * price
                nxt = mask | (1 << k)
                if nd < best[nxt, k]:
                    best[nxt, k] = nd
                    back[nxt, k] = j
    last = 0
    for j in range(1, m):
        if (
            best[full, j] + beta * total * exit_m[j]
            < best[full, last] + beta * total * exit_m[last]
        ):
            last = j
    mask = full
    for pos in range(m - 1, -1, -1):
        order[pos] = last + 1
        prev = back[mask, last]
        mask ^= 1 << last
        last = prev
    return order


class BlendedRule(RegionRule):
    """RegionRule whose tour is :func:`blended_tour` (keep_m: the goal being
    driven to is kept while its blended cost is within keep_m x W of the best)."""

    def __init__(self, net, decay, threshold, tour, keep_m, alpha, weight, beta=0.0):
        super().__init__(net, decay, threshold, tour, keep_m)
        self.alpha, self.weight_kind, self.beta = alpha, weight, beta

    def _tour(self, codes, phi, view, goals, path):
        from curiosity_mapper.actors.explorer.planning import pair_cells
        from curiosity_mapper.actors.explorer.region import CURRENT, LAST

        order = np.argsort(path, kind="stable")
        p = self._ask(codes, phi, goals, order, 2 * self.tour, self.tour)
        nodes = [i for i in order if p[i] >= self.threshold][: self.tour]
        out = LAST - path
        if not nodes:
            return out
        cells = np.array([goals[i] for i in nodes], np.int64).reshape(-1, 2)
        metres = np.zeros((len(nodes) + 1, len(nodes) + 1))
        metres[0, 1:] = path[nodes]
        metres[1:, 1:] = pair_cells(view.cost, cells[:, 0], cells[:, 1]) * view.resolution
        metres[~np.isfinite(metres)] = 1e6
        if self.weight_kind == "gain":
            w = np.exp(phi[nodes, FEATURES.index("log_gain")]) - GAIN_FLOOR
        else:
            w = np.ones(len(nodes))
        w = np.maximum(w, 1e-3)
        exit_m = np.zeros(len(nodes))
        others = [i for i in range(len(goals)) if i not in nodes]
        if self.beta > 0 and others:
            from curiosity_mapper.common.planning import cost_to_go

            for a, i in enumerate(nodes):
                field = cost_to_go(view.cost, *goals[i])
                exit_m[a] = min(field[goals[o]] for o in others) * view.resolution
            exit_m[~np.isfinite(exit_m)] = 0.0

        def cost(order_):
            stops, c, seen = [0, *order_], 0.0, 0.0
            for a, b in zip(stops[:-1], stops[1:], strict=True):
                c += metres[a, b] * (self.alpha * w.sum() + (1 - self.alpha) * (w.sum() - seen))
                seen += w[b - 1]
            return c + self.beta * w.sum() * exit_m[order_[-1] - 1]

        best = blended_tour(metres, w, self.alpha, exit_m, self.beta)
        current = [a for a, i in enumerate(nodes, 1) if phi[i, CURRENT] > 0.5]
        if self.keep_m > 0 and current and best[0] != current[0]:
            forced = metres.copy()
            forced[0, 1:] = 1e9
            forced[0, current[0]] = metres[0, current[0]]
            kept = blended_tour(forced, w, self.alpha, exit_m, self.beta)
            if cost(kept) <= cost(best) + self.keep_m * w.sum():
                best = kept
        for rank, node in enumerate(best):
            out[nodes[node - 1]] = -float(rank)
        return out


def run_one(job):
    flat, kind, alpha, weight, poses, beta = job
    env = make_env(EnvConfig(world=f"flat:{flat}", pose_source=poses, completeness_goal=MARK))
    torch.set_num_threads(1)
    if kind == "info-gain":
        policy = make_planner(kind, env)
    else:
        rule, meta = load_explorer(MODEL)
        r = meta["rule"]
        blended = BlendedRule(
            rule.net, r["decay"], r["threshold"], r["tour"], r["keep_m"], alpha, weight, beta
        )
        settings = {k: v for k, v in meta["chooser"].items() if k not in ROBOT_FIELDS}
        policy = make_chooser(env, blended if kind == "blended" else rule, **settings)
    row = probe_run(env, policy, MARK)
    return {"flat": flat, "kind": kind, "alpha": alpha, "weight": weight, "beta": beta, **row}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    probe_arguments(p, jobs=2)
    p.add_argument("--alphas", default="0.5,0")
    p.add_argument("--weight", default="gain", choices=("gain", "one"))
    p.add_argument("--betas", default="0", help="comma list: weight of the exit metres")
    p.add_argument("--poses", default="truth")
    args = p.parse_args()
    if not (args.first >= 100 and args.first + args.flats <= 200):
        raise SystemExit("validation flats only: seeds 100-199")
    flats = range(args.first, args.first + args.flats)
    grid = [(float(a), float(b)) for a in args.alphas.split(",") for b in args.betas.split(",")]
    kinds = [("info-gain", 1.0, 0.0), ("shipped", 1.0, 0.0)] + [("blended", a, b) for a, b in grid]
    jobs = [(f, k, a, args.weight, args.poses, b) for k, a, b in kinds for f in flats]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(run_one, jobs))
    base = {k: [r["m"] for r in rows if r["kind"] == k] for k in ("info-gain", "shipped")}
    for k, a, b in kinds[1:]:
        rs = [r for r in rows if r["kind"] == k and r["alpha"] == a and r["beta"] == b]
        metres = [r["m"] for r in rs]
        out = {
            "kind": k,
            "alpha": a,
            "beta": b,
            "weight": args.weight,
            "total_m": round(sum(metres), 1),
            "reached": sum(r["reached"] for r in rs),
            "crashes": sum(r["crashed"] for r in rs),
            "vs_info_gain": paired_geomean(metres, base["info-gain"]),
            "vs_shipped": paired_geomean(metres, base["shipped"]),
        }
        print(json.dumps(out), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
