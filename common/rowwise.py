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
- ReLU between layers, then the sigmoid (forward speed) and tanh (turn
  rate) of the two outputs in double precision.

It answers within 1e-6 of torch's :class:`~curiosity_mapper.common.policy.Actor`
(float32, another summation order) and is bit-identical across batch sizes
by construction; :func:`forward_rows_reference` is its plain twin (numpy
float32 arrays, the same order; the tests hold them equal). Measured on
this project's 2-vCPU machine (the 3 x 512 actor): 0.15 ms for one row
against torch's 1.9 ms, under load.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def forward_rows(obs, scale, weights, biases, out):
    """``out[r] = (sigmoid, tanh)`` of the network for each row of ``obs``."""
    layers = len(weights)
    for r in range(obs.shape[0]):
        h = obs[r] / scale
        for k in range(layers):
            w = weights[k]
            y = biases[k].copy()
            for i in range(w.shape[0]):
                xi = h[i]
                if xi != 0.0:
                    for j in range(w.shape[1]):
                        y[j] += xi * w[i, j]
            if k < layers - 1:
                for j in range(y.shape[0]):
                    if y[j] < 0.0:
                        y[j] = 0.0
            h = y
        out[r, 0] = 1.0 / (1.0 + math.exp(-np.float64(h[0])))
        out[r, 1] = math.tanh(np.float64(h[1]))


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
