"""experiments/segment_frontiers.py: the pieces partition each cluster."""

from __future__ import annotations

import numpy as np

from curiosity_mapper.actors.planners.base import label_frontiers
from tests.script_module import load_script


def test_the_pieces_partition_every_cluster_by_its_blocks():
    mod = load_script("segment_frontiers")
    rng = np.random.default_rng(5)
    for _ in range(20):
        labels, count = label_frontiers(rng.random((40, 50)) < 0.3)
        block = int(rng.integers(1, 12))
        seg, n, cluster = mod.pieces(labels, block)
        assert np.array_equal(seg >= 0, labels >= 0) and n == len(cluster)
        ys, xs = np.nonzero(labels >= 0)
        # every piece: one cluster's cells in one block, and all of them
        assert np.array_equal(cluster[seg[ys, xs]], labels[ys, xs])
        blocks = {}
        for y, x in zip(ys, xs, strict=True):
            blocks.setdefault(seg[y, x], set()).add((labels[y, x], y // block, x // block))
        assert all(len(b) == 1 for b in blocks.values()) and len(blocks) == n
    whole, _ = label_frontiers(np.ones((6, 6), bool))
    assert mod.pieces(whole, 100)[1] == 1  # a block larger than the map: the cluster
