"""The row-wise forward pass: its numba kernel against the plain twin, one
row against a batch, and both against torch's network."""

import numpy as np
import pytest
import torch

from curiosity_mapper.common.policy import Actor, load_policy
from curiosity_mapper.common.rowwise import RowwiseActor, forward_rows_reference

POLICY = "results/policies/curiosity_env1.pt"


def observations(n: int, dim: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    obs = rng.uniform(0.0, 10.0, (n, dim)).astype(np.float32)
    obs[:, -7:] = rng.uniform(-1.0, 1.0, (n, 7))
    obs[::3, 5] = 0.0  # exact zeros take the kernel's skip
    return obs


def small_actor(seed: int, dim: int = 20, hidden: int = 24, layers: int = 3) -> Actor:
    torch.manual_seed(seed)
    scale = np.linspace(1.0, 3.0, dim).astype(np.float32)
    return Actor(dim, hidden, layers, scale).eval()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_kernel_equals_its_twin_bit_for_bit(seed):
    rows = RowwiseActor(small_actor(seed))
    obs = observations(40, 20, seed)
    twin = forward_rows_reference(obs, rows.scale, list(rows.weights), list(rows.biases))
    assert np.array_equal(rows.act(obs), twin)


def test_an_answer_does_not_depend_on_the_rows_beside_it():
    actor, _ = load_policy(POLICY)
    rows = RowwiseActor(actor)
    obs = observations(37, rows.obs_dim)
    together = rows.act(obs)
    alone = np.concatenate([rows.act(obs[i : i + 1]) for i in range(len(obs))])
    assert np.array_equal(together, alone)
    assert np.array_equal(rows.act(obs[::-1])[::-1], together)  # another order, same bits
    twin = forward_rows_reference(obs[:2], rows.scale, list(rows.weights), list(rows.biases))
    assert np.array_equal(together[:2], twin)  # the shipped 3 x 512 network too
    with torch.no_grad():
        ref = actor(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(together, ref, atol=1e-6)  # torch sums in another order
    assert together.dtype == np.float32 and together.shape == (37, 2)
