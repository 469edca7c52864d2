"""The actor network's forward pass, one row at a time: the same answer for
an observation whatever else shares the pass.

A matrix product of a batch takes other MKL kernels for other row counts, so
torch's answer for one observation differs in the last bits (3.9e-7 on the
shipped policy) between a pass of one row and a pass of many. A policy server
that batches requests from many clients must not let one client's answer
depend on who else asked at the same moment. This kernel computes each row
on its own, in a fixed order, with no reduction across rows:

- layer by layer, ``y = b; for i: y += x[i] * W[i, :]`` over the weights
  laid out (in, out): each output accumulates its inputs in index order, and
  the SIMD lanes run across outputs, never across the terms of one sum, so
  vectorising does not change a result;
- inputs that are exactly 0 (about half of them after a ReLU) are skipped,
  the same way for every row;
- rows share each read of a weight row in tiles of 8, which changes no
  row's order of summation;
- ReLU between layers, then the sigmoid (forward speed) and tanh (turn
  rate) of the two outputs in double precision.

It answers within 1e-6 of torch's :class:`~curiosity_mapper.common.policy.Actor`
(float32, another summation order) and is bit-identical across batch sizes
by construction; :func:`forward_rows_reference` is its plain twin (numpy
float32 arrays, the same order; the tests hold them equal).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

TILE = 8  # rows that share one pass over each weight row (the order within a row is fixed)


@nb.njit(cache=True, nogil=True)
def forward_rows(obs, scale, weights, biases, out):
    """``out[r] = (sigmoid, tanh)`` of the network for each row of ``obs``.

    Rows go through in tiles of :data:`TILE`, so each weight row is read once
    per tile rather than once per row; within a row the sums run in input
    order whatever the tile, so the tiling changes no bit."""
    layers = len(weights)
    n = obs.shape[0]
    for t in range(0, n, TILE):
        rows = min(TILE, n - t)
        h = np.empty((rows, obs.shape[1]), np.float32)
        for r in range(rows):
            h[r] = obs[t + r] / scale
        for k in range(layers):
            w = weights[k]
            y = np.empty((rows, w.shape[1]), np.float32)
            for r in range(rows):
                y[r] = biases[k]
            for i in range(w.shape[0]):
                for r in range(rows):
                    xi = h[r, i]
                    if xi != 0.0:
                        for j in range(w.shape[1]):
                            y[r, j] += xi * w[i, j]
            if k < layers - 1:
                for r in range(rows):
                    for j in range(y.shape[1]):
                        if y[r, j] < 0.0:
                            y[r, j] = 0.0
            h = y
        for r in range(rows):
            out[t + r, 0] = 1.0 / (1.0 + math.exp(-np.float64(h[r, 0])))
            out[t + r, 1] = math.tanh(np.float64(h[r, 1]))


def forward_rows_reference(obs, scale, weights, biases) -> np.ndarray:
    """Plain twin of :func:`forward_rows`: (n, 2) float32."""
    out = np.empty((obs.shape[0], 2), np.float32)
    for r in range(obs.shape[0]):
        h = obs[r] / scale
        for k, (w, b) in enumerate(zip(weights, biases, strict=True)):
            y = b.copy()
            for i in range(w.shape[0]):
                if h[i] != 0.0:
                    y = y + h[i] * w[i]
            h = np.maximum(y, np.float32(0.0)) if k < len(weights) - 1 else y
        out[r] = (1.0 / (1.0 + math.exp(-float(h[0]))), math.tanh(float(h[1])))
    return out


class RowwiseActor:
    """An :class:`~curiosity_mapper.common.policy.Actor`'s weights, laid out
    for :func:`forward_rows`; ``act(obs (n, d)) -> (n, 2)``."""

    def __init__(self, actor) -> None:
        state = {k: v.detach().cpu().numpy() for k, v in actor.state_dict().items()}
        names = [k[: -len(".weight")] for k in state if k.endswith(".weight")]
        self.scale = np.ascontiguousarray(state["obs_scale"], np.float32)
        self.weights = nb.typed.List(
            [np.ascontiguousarray(state[n + ".weight"].T, np.float32) for n in names]
        )
        self.biases = nb.typed.List([np.array(state[n + ".bias"], np.float32) for n in names])
        self.obs_dim = int(self.scale.shape[0])

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.ascontiguousarray(obs, np.float32)
        out = np.empty((obs.shape[0], 2), np.float32)
        forward_rows(obs, self.scale, self.weights, self.biases, out)
        return out
