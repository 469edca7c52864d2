"""experiments/latency_tour.py: the probe's tour solver against every order."""

from __future__ import annotations

import itertools

import numpy as np

from curiosity_mapper.actors.explorer.planning import shortest_open_tour
from tests.script_module import load_script


def _cost(metres, weight, alpha, exit_m, beta, order) -> float:
    stops, total, seen, cost = [0, *order], weight.sum(), 0.0, 0.0
    for a, b in zip(stops[:-1], stops[1:], strict=True):
        cost += metres[a, b] * (alpha * total + (1 - alpha) * (total - seen))
        seen += weight[b - 1]
    return cost + beta * total * exit_m[order[-1] - 1]


def test_the_blended_tour_is_the_cheapest_order_and_at_one_the_shipped_tour():
    mod = load_script("latency_tour")
    rng = np.random.default_rng(3)
    for _ in range(60):
        n = int(rng.integers(2, 7))
        points = rng.uniform(0, 10, (n, 2))
        metres = np.hypot(*(points[:, None] - points[None]).transpose(2, 0, 1))
        weight, exit_m = rng.uniform(0.1, 5, n - 1), rng.uniform(0, 5, n - 1)
        for alpha, beta in ((1.0, 0.0), (0.5, 0.0), (0.0, 0.0), (1.0, 1.0)):
            got = list(mod.blended_tour(metres, weight, alpha, exit_m, beta))
            args = (metres, weight, alpha, exit_m, beta)
            best = min(_cost(*args, o) for o in itertools.permutations(range(1, n)))
            assert abs(_cost(*args, got) - best) < 1e-9
            if (alpha, beta) == (1.0, 0.0):
                assert got == list(shortest_open_tour(metres))
