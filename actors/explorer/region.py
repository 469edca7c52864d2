"""Does a frontier lead anywhere? The learned explorer's model of the unseen map.

Many of the frontiers a planner drives to open onto no more than a sliver of
unseen floor: the gaps an 80-beam scan leaves between its beams in a room
already seen, a corner behind a box. Told by the true world which frontiers
open onto less than one square metre, and visiting those last, information
gain per metre drives 11 % less path on validation flats (``docs/
experiment-log.md``). :class:`RegionNet` learns that from the map alone:
P(the unseen floor behind a candidate > ``tiny`` m2) from two crops of the
map round the candidate's goal and the chooser's features:

- a fine crop, :data:`FINE` x :data:`FINE` cells (3.2 m at 5 cm), one code
  per cell: unknown, free or wall (:func:`map_codes`);
- a coarse crop, :data:`COARSE` x :data:`COARSE` blocks of :data:`POOL` x
  :data:`POOL` cells (10 m at 25 cm): how many of each block's cells are
  unknown, free and wall, so that it sees where the explored part of the
  map ends.

The crops are cut from the planning grid; on one merged to 10 cm
(``ChooserConfig.merge`` 2) :data:`CROPS` keeps them about as many metres
wide with fewer cells.

:class:`RegionRule` ranks the candidates the model thinks open onto more
than ``tiny`` by information gain per metre (``log_gain - decay x path_m``),
or, with ``tour`` > 0, drives to the first node of the shortest open tour
over the ``tour`` nearest of them (Dijkstra metres between them, Held and
Karp's exact programme); the others come after them, nearest first: a frontier judged
wrongly is visited later, never dropped, so coverage does not depend on
the model being right. :func:`unseen_area` is the label, from the true world (training
only).
"""

from __future__ import annotations

import numba as nb
import numpy as np
import torch
from torch import nn

from curiosity_mapper.actors.explorer.chooser import FEATURES
from curiosity_mapper.actors.explorer.planning import pair_cells, shortest_open_tour
from curiosity_mapper.actors.planners.base import label_frontiers
from curiosity_mapper.common.occupancy import cell_overlap

FINE = 64  # cells each side of the fine crop
POOL, COARSE = 5, 40  # the coarse crop: COARSE x COARSE blocks of POOL x POOL cells
# (FINE, POOL, COARSE) by the planning grid's merge: 3.2 m and about 10 m wide
CROPS = {1: (FINE, POOL, COARSE), 2: (32, 3, 34)}
UNKNOWN, FREE, WALL = 0, 1, 2
LAST = -1e9  # the score floor under which the candidates judged tiny are ranked
CURRENT = FEATURES.index("current_goal")
FIRST_ASKED = 3  # candidates the model judges first, in the rule's order
# typical magnitudes of FEATURES (metres to ~10, logs to ~5, the rest ~1)
FEATURE_SCALE = (5.0, 10.0, 2.0, 10.0, 1.0, 1.0, 1.0, 10.0, 10.0, 1.0)
# What the model does not see: which goal is being driven to and how far the
# robot must turn to it describe the driver, not the map. Fed back, the first
# made the judgement flip with the choice (a robot stood 490 actions between
# two goals, each judged closed while it was the one being driven to).
UNSEEN_FEATURES = ("current_goal", "heading_cos")


def map_codes(known: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """One code per cell: :data:`UNKNOWN`, :data:`FREE` (seen, not a wall) or :data:`WALL`."""
    codes = known.astype(np.uint8)  # FREE == 1
    codes[walls] = WALL
    return codes


def fine_crops(codes: np.ndarray, goals, size: int = FINE) -> np.ndarray:
    """``(n, size, size)`` uint8 crops of ``codes`` centred on each goal cell
    (iy, ix); unknown beyond the grid."""
    h, w = codes.shape
    half = size // 2
    out = np.zeros((len(goals), size, size), np.uint8)  # UNKNOWN == 0
    for i, (gy, gx) in enumerate(goals):
        y0, x0 = gy - half, gx - half
        ya, yb, xa, xb = max(y0, 0), min(y0 + size, h), max(x0, 0), min(x0 + size, w)
        if ya < yb and xa < xb:
            out[i, ya - y0 : yb - y0, xa - x0 : xb - x0] = codes[ya:yb, xa:xb]
    return out


@nb.njit(cache=True, nogil=True)
def block_counts(codes, pool=POOL):
    """``(3, ceil(h / pool), ceil(w / pool))`` uint8: unknown, free and wall
    cells in each block (cells beyond the grid count as unknown)."""
    h, w = codes.shape
    hp, wp = (h + pool - 1) // pool, (w + pool - 1) // pool
    counts = np.zeros((3, hp, wp), np.uint8)
    for y in range(h):
        for x in range(w):
            counts[codes[y, x], y // pool, x // pool] += 1
    full = pool * pool
    for by in range(hp):
        for bx in range(wp):
            counts[UNKNOWN, by, bx] = full - counts[FREE, by, bx] - counts[WALL, by, bx]
    return counts


def block_counts_reference(codes: np.ndarray, pool: int = POOL) -> np.ndarray:
    """Plain twin of :func:`block_counts`."""
    h, w = codes.shape
    hp, wp = -(-h // pool), -(-w // pool)
    full = np.zeros((hp * pool, wp * pool), np.uint8)
    full[:h, :w] = codes
    blocks = full.reshape(hp, pool, wp, pool)
    return np.stack([(blocks == k).sum((1, 3)) for k in (UNKNOWN, FREE, WALL)]).astype(np.uint8)


def coarse_crops(codes: np.ndarray, goals, pool: int = POOL, size: int = COARSE) -> np.ndarray:
    """``(n, 3, size, size)`` uint8 crops of :func:`block_counts` (blocks of
    ``pool`` cells) round each goal's block; all unknown beyond the grid."""
    counts = block_counts(codes, pool)
    _, hp, wp = counts.shape
    half = size // 2
    pad = np.zeros((3, hp + size, wp + size), np.uint8)
    pad[UNKNOWN] = pool * pool
    pad[:, half : half + hp, half : half + wp] = counts
    out = np.empty((len(goals), 3, size, size), np.uint8)
    for i, (gy, gx) in enumerate(goals):
        by, bx = gy // pool, gx // pool
        out[i] = pad[:, by : by + size, bx : bx + size]
    return out


def crops(codes: np.ndarray, goals, geometry=CROPS[1]) -> tuple[np.ndarray, np.ndarray]:
    """Both crops of each goal, at ``geometry`` (``(fine, pool, coarse)``, :data:`CROPS`)."""
    fine, pool, coarse = geometry
    return fine_crops(codes, goals, fine), coarse_crops(codes, goals, pool, coarse)


def unseen_area(known: np.ndarray, solid: np.ndarray, goals, resolution: float) -> np.ndarray:
    """The label: for each goal cell, the true floor (m2) not yet seen that
    its 5 x 5 window touches: the 8-connected components of (not ``solid``
    and not ``known``) cells reaching into the window, summed."""
    return area_behind(*unseen_regions(known, solid, resolution), goals)


def unseen_regions(known: np.ndarray, solid: np.ndarray, resolution: float):
    """The unseen floor's 8-connected components (labels, -1 elsewhere) and
    each one's area (m2)."""
    labels, count = label_frontiers(~solid & ~known)
    return labels, np.bincount(labels[labels >= 0], minlength=count) * resolution**2


def area_behind(labels: np.ndarray, sizes: np.ndarray, goals, merge: int = 1) -> np.ndarray:
    """Per goal cell, the areas of the components reaching into its 5 x 5
    window, summed (``goals`` in cells of ``merge`` x ``merge`` of ``labels``'
    cells: the same window, in ``labels``' cells: a goal lies two of its own
    cells from the unseen)."""
    out = np.zeros(len(goals))
    f = merge
    for i, (gy, gx) in enumerate(goals):
        window = labels[max(f * (gy - 2), 0) : f * (gy + 3), max(f * (gx - 2), 0) : f * (gx + 3)]
        out[i] = sizes[np.unique(window[window >= 0])].sum()
    return out


def _tower() -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(3, 8, 3, stride=2, padding=1), nn.ReLU(),
        nn.Conv2d(8, 16, 3, stride=2, padding=1), nn.ReLU(),
        nn.Conv2d(16, 16, 3, stride=2, padding=1), nn.ReLU(),
        nn.AdaptiveAvgPool2d(2),
    )  # fmt: skip


class RegionNet(nn.Module):
    """The logit of P(unseen floor behind a candidate > tiny): a small CNN on
    each crop, their outputs and the scaled features through an MLP. Its
    towers pool to 2 x 2 whatever the crops' size; ``geometry`` (:data:`CROPS`)
    is the size it cuts them at."""

    def __init__(self, hidden: int = 32, geometry=CROPS[1]) -> None:
        super().__init__()
        self.hidden = hidden
        self.geometry = tuple(int(g) for g in geometry)
        self.register_buffer("scale", torch.tensor(FEATURE_SCALE, dtype=torch.float32))
        seen = [0.0 if f in UNSEEN_FEATURES else 1.0 for f in FEATURES]
        self.register_buffer("seen", torch.tensor(seen), persistent=False)
        self.register_buffer("one_hot_rows", torch.eye(3), persistent=False)  # code -> one-hot
        self.fine, self.coarse = _tower(), _tower()
        self.head = nn.Sequential(
            nn.Linear(2 * 16 * 4 + len(FEATURES), hidden), nn.ReLU(), nn.Linear(hidden, 1)
        )

    def forward(self, fine: torch.Tensor, coarse: torch.Tensor, phi: torch.Tensor) -> torch.Tensor:
        """``(n, FINE, FINE)`` codes, ``(n, 3, COARSE, COARSE)`` counts and
        ``(n, F)`` features -> ``(n,)`` logits."""
        # The one-hot planes by a lookup: the same tensor, strides included, as
        # one_hot(...).permute(...).float(), in a third of the time.
        x = nn.functional.embedding(fine.int(), self.one_hot_rows).permute(0, 3, 1, 2)
        z = coarse.float() / (self.geometry[1] ** 2)
        f = phi.float() / self.scale * self.seen
        parts = [self.fine(x).flatten(1), self.coarse(z).flatten(1), f]
        return self.head(torch.cat(parts, 1)).squeeze(1)

    @torch.no_grad()
    def p_open(self, codes: np.ndarray, goals, phi: np.ndarray) -> np.ndarray:
        """P(open) of each candidate of one replan (numpy in, numpy out)."""
        if len(goals) == 0:
            return np.zeros(0)
        fine, coarse = crops(codes, goals, self.geometry)
        logits = self(
            torch.from_numpy(fine),
            torch.from_numpy(coarse),
            torch.from_numpy(np.asarray(phi, np.float32)),
        )
        return torch.sigmoid(logits).double().numpy()


class RegionRule:
    """The learned explorer's score: among the candidates judged open (P >=
    ``threshold``), information gain per metre (``tour`` 0) or the order of
    the shortest open tour over the ``tour`` nearest by path; the rest after
    them, nearest first. ``net`` None judges every candidate open: info-gain's
    rule at ``decay``. A scorer that reads the map: the chooser calls it with
    its view and the candidates' goals."""

    reads_map = True

    def __init__(
        self,
        net: RegionNet | None,
        decay: float,
        threshold: float,
        tour: int = 0,
        keep_m: float = 0.0,
    ) -> None:
        if tour < 0 or keep_m < 0:
            raise ValueError(f"tour and keep_m must be >= 0, got {tour} and {keep_m}")
        self.net, self.decay, self.threshold, self.tour = net, decay, threshold, int(tour)
        self.keep_m = float(keep_m)  # a tour from the current goal no longer than best + this
        self.last_open: np.ndarray | None = None  # the last replan's P(open)

    def __call__(self, phi: np.ndarray, view=None, goals=None) -> np.ndarray:
        gain, path = phi[:, FEATURES.index("log_gain")], phi[:, FEATURES.index("path_m")]
        score = gain - self.decay * path
        self.last_open = None
        if self.net is None or view is None or len(score) < 2:  # one candidate: no choice
            return score
        codes = map_codes(view.known, view.walls)
        if self.tour:
            return self._tour(codes, phi, view, goals, path)
        # Only the best open candidate is driven to: ask the model about the
        # candidates in the rule's order, a few at a time, until one is open
        # (the rest keep the rule's score, below it). P stays NaN where not asked.
        p = self._ask(codes, phi, goals, np.argsort(-score, kind="stable"), FIRST_ASKED, 1)
        return np.where(p < self.threshold, LAST - path, score)  # NaN < t is False: kept

    def _ask(self, codes, phi, goals, order, first: int, wanted: int) -> np.ndarray:
        """P(open) of the candidates in ``order``: the first ``first``, then
        as many more as were asked (the asked set doubles), until ``wanted``
        are open; NaN where not asked. The net's cost grows with the batch:
        a replan among 70 candidates whose nearest 16 held too few open ones
        used to ask about the other 54 at once."""
        p = np.full(len(phi), np.nan)
        asked = 0
        while asked < len(order):
            chunk = order[asked : asked + max(first, asked, 1)]
            p[chunk] = self.net.p_open(codes, [goals[i] for i in chunk], phi[chunk])
            asked += len(chunk)
            if (p >= self.threshold).sum() >= wanted:  # NaN >= t is False
                break
        self.last_open = p
        return p

    def _tour(self, codes, phi, view, goals, path) -> np.ndarray:
        # The tour visits the `tour` nearest open candidates: ask the model
        # nearest first until that many are open; the first node on the
        # shortest open tour over them scores highest, the rest (never driven to
        # before the next replan) after, and the unasked and the dead ends
        # last, nearest first.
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
        metres[~np.isfinite(metres)] = 1e6  # one component: cannot happen; kept finite
        best = shortest_open_tour(metres)
        current = [a for a, i in enumerate(nodes, 1) if phi[i, CURRENT] > 0.5]
        if self.keep_m > 0 and current and best[0] != current[0]:
            # Two tours of nearly one length swap places as the robot moves a
            # few centimetres, and the robot turns back and forth between
            # their first nodes: keep the goal being driven to while a tour
            # from it is at most keep_m longer.
            forced = metres.copy()
            forced[0, 1:] = 1e9
            forced[0, current[0]] = metres[0, current[0]]
            kept = shortest_open_tour(forced)
            if _length(metres, kept) <= _length(metres, best) + self.keep_m:
                best = kept
        for rank, node in enumerate(best):
            out[nodes[node - 1]] = -float(rank)
        return out


def _length(metres: np.ndarray, order) -> float:
    """Metres of the open tour from node 0 through ``order``."""
    stops = [0, *order]
    return float(sum(metres[a, b] for a, b in zip(stops[:-1], stops[1:], strict=True)))


def world_solid_on(world, grid) -> np.ndarray:
    """The world's solid cells on ``grid``'s cells (:func:`~curiosity_mapper.
    common.occupancy.cell_overlap`), solid beyond the world."""
    on_world, on_grid = cell_overlap(world, grid)
    solid = np.ones(grid.hits.shape, bool)
    solid[on_grid] = world.solid[on_world].astype(bool)
    return solid


class TrueOpen:
    """The true world's answer where :class:`RegionNet` guesses (training
    only): a candidate is open when at least ``tiny`` m2 of unseen floor lie
    behind it. It stands in for the net in :class:`RegionRule`."""

    def __init__(self, env, tiny: float, merge: int = 1) -> None:
        self.env, self.tiny, self.merge = env, tiny, int(merge)  # merge: the planning grid's
        self._solid: dict = {}
        self._last: tuple | None = None  # (known, labels, sizes) of the last map labelled

    def areas(self, known: np.ndarray, goals) -> np.ndarray:
        if self.merge > 1:
            # Labelled on the SLAM grid, goals in merged cells: on the merged
            # grid the cells the beams missed between seen ones join the pockets
            # behind small frontiers into one region, and with that label the
            # truth itself drove 0.98 x info-gain's path instead of 0.89 x.
            known = self.env.pose_source.map().visits > 0
        # A recording rule driven by this judge asks about one replan's map
        # twice (its label, then the rule's choice): label it once.
        if self._last is None or not np.array_equal(self._last[0], known):
            grid = self.env.pose_source.map()
            if known.shape not in self._solid:
                self._solid[known.shape] = world_solid_on(self.env.world, grid)
            regions = unseen_regions(known, self._solid[known.shape], grid.resolution)
            self._last = (known.copy(), *regions)
        return area_behind(self._last[1], self._last[2], goals, self.merge)

    def p_open(self, codes: np.ndarray, goals, phi) -> np.ndarray:
        return (self.areas(codes != UNKNOWN, goals) >= self.tiny).astype(np.float64)


class RecordingRule(RegionRule):
    """:class:`RegionRule` that keeps, at every replan, each candidate's crops,
    features and true unseen area (``truth``: a :class:`TrueOpen`): the
    training data."""

    def __init__(self, net, decay: float, threshold: float, truth: TrueOpen, geometry=CROPS[1]):
        super().__init__(net, decay, threshold)
        self.truth, self.geometry, self._kept = truth, tuple(geometry), []

    def __call__(self, phi, view=None, goals=None):
        if view is not None:
            codes = map_codes(view.known, view.walls)
            area = self.truth.areas(view.known, goals)
            self._kept.append((*crops(codes, goals, self.geometry), phi, area))
        return super().__call__(phi, view, goals)

    def samples(self) -> dict[str, np.ndarray]:
        """What was kept, one row per candidate and replan (``replan``: its index)."""
        kept = self._kept
        fine, _, coarse = self.geometry
        if not kept:
            return {
                "fine": np.zeros((0, fine, fine), np.uint8),
                "coarse": np.zeros((0, 3, coarse, coarse), np.uint8),
                "phi": np.zeros((0, len(FEATURES)), np.float32),
                "area": np.zeros(0, np.float32),
                "replan": np.zeros(0, np.int32),
            }
        return {
            "fine": np.concatenate([k[0] for k in kept]),
            "coarse": np.concatenate([k[1] for k in kept]),
            "phi": np.concatenate([k[2] for k in kept]).astype(np.float32),
            "area": np.concatenate([k[3] for k in kept]).astype(np.float32),
            "replan": np.concatenate([np.full(len(k[3]), i, np.int32) for i, k in enumerate(kept)]),
        }


__all__ = [
    "COARSE",
    "CROPS",
    "FINE",
    "POOL",
    "RecordingRule",
    "RegionNet",
    "RegionRule",
    "TrueOpen",
    "area_behind",
    "block_counts",
    "coarse_crops",
    "crops",
    "fine_crops",
    "map_codes",
    "unseen_area",
    "unseen_regions",
    "world_solid_on",
]
