"""n-step returns: the learner's window against a plain-Python twin, through ingest."""

import numpy as np
import pytest
import torch

from curiosity_mapper.common.codec import decode, encode
from curiosity_mapper.learner.config import DDPGConfig
from curiosity_mapper.learner.ddpg import DDPG, Batch
from curiosity_mapper.learner.ingest import Ingest
from curiosity_mapper.learner.nstep import NStepWindow
from curiosity_mapper.learner.replay import ReplayBuffer

OBS = 5


def stream(rng, steps):
    """Consecutive steps of several episodes: some terminated, some truncated."""
    obs = rng.normal(size=(steps + 1, OBS)).astype(np.float32)
    rew = rng.normal(size=steps).astype(np.float32)
    act = rng.random((steps, 2)).astype(np.float32)
    term = np.zeros(steps, np.float32)
    end = np.zeros(steps, np.float32)
    for t in rng.choice(steps, size=steps // 9, replace=False):
        end[t] = 1.0
        term[t] = float(rng.random() < 0.5)  # the others are truncations
    return obs[:-1], act, rew, obs[1:], term, end


def twin(obs, act, rew, nxt, term, end, n, gamma):
    """By hand: for each t, sum gamma^i r over the next n steps of t's episode,
    stopping after an episode end or the end of the stream."""
    out = []
    T = len(rew)
    for t in range(T):
        ret, k = 0.0, 0
        while k < n and t + k < T:
            ret += gamma**k * float(rew[t + k])
            k += 1
            if end[t + k - 1]:
                break
        last = t + k - 1
        out.append((obs[t], act[t], ret, nxt[last], term[last], gamma**k))
    return out


@pytest.mark.parametrize("n", [1, 2, 5])
def test_window_matches_the_plain_python_twin_over_any_batching(n):
    rng = np.random.default_rng(n)
    parts = stream(rng, 200)
    want = twin(*parts, n=n, gamma=0.9)
    window = NStepWindow(n, 0.9)
    got = []
    cuts = np.sort(rng.choice(np.arange(1, 200), size=12, replace=False))
    for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, 200], strict=True):
        got.append(window.push(*(p[lo:hi] for p in parts)))
    got.append(window.flush(OBS))
    cols = [np.concatenate(c) for c in zip(*got, strict=True)]
    assert len(cols[2]) == 200 and window.pending == 0  # one n-step transition per step
    for c, w in zip(cols[:6], zip(*want, strict=True), strict=True):  # [6]: origin
        np.testing.assert_allclose(c, np.asarray(w, np.float32), rtol=1e-5, atol=1e-6)


def test_window_holds_steps_until_their_return_is_known():
    window = NStepWindow(3, 0.5)
    obs = np.arange(4 * OBS, dtype=np.float32).reshape(4, OBS)
    zeros = np.zeros(4, np.float32)
    out = window.push(
        obs, np.zeros((4, 2)), np.array([1, 2, 4, 8], np.float32), obs + 1, zeros, zeros
    )
    assert len(out[2]) == 2 and window.pending == 2
    np.testing.assert_allclose(out[2], [1 + 0.5 * 2 + 0.25 * 4, 2 + 0.5 * 4 + 0.25 * 8])
    np.testing.assert_allclose(out[5], [0.125, 0.125])
    np.testing.assert_array_equal(out[3][0], obs[2] + 1)  # bootstraps from s_{t+3}
    rest = window.flush(OBS)  # the stream stopped: shorter horizons, nothing lost
    np.testing.assert_allclose(rest[2], [4 + 0.5 * 8, 8])
    np.testing.assert_allclose(rest[5], [0.25, 0.5])


def test_target_uses_the_stored_discount():
    agent = DDPG(DDPGConfig(hidden=16, batch_size=8), OBS, np.ones(OBS, np.float32))
    b = Batch(
        torch.randn(8, OBS),
        torch.rand(8, 2),
        torch.randn(8),
        torch.randn(8, OBS),
        torch.zeros(8),
        torch.full((8,), 0.5),
    )
    with torch.no_grad():
        q = agent.critic_target(b.next_obs, agent.actor_target(b.next_obs))
    torch.testing.assert_close(agent.target_value(b), b.reward + 0.5 * q)
    one_step = Batch(b.obs, b.action, b.reward, b.next_obs, b.terminated)  # no discount: gamma
    torch.testing.assert_close(agent.target_value(one_step), b.reward + 0.99 * q)


def batch(seq, rew, end=None, incarnation="x", term=None):
    n = len(rew)
    obs = np.zeros((n, OBS), np.float32)
    term = np.zeros(n) if term is None else np.asarray(term, np.float32)
    fields = dict(
        actor="a0",
        incarnation=incarnation,
        seq=seq,
        policy_version=0,
        obs=obs,
        action=np.zeros((n, 2)),
        reward=np.asarray(rew, np.float32),
        next_obs=obs,
        terminated=term,
    )
    if end is not None:
        fields["episode_end"] = np.asarray(end, np.float32)
    return encode("transitions", **fields)


def test_ingest_assembles_n_step_returns_and_flushes_on_restart_and_stop():
    replay = ReplayBuffer(100, OBS, gamma=0.5)
    ingest = Ingest(replay, OBS, n_step=2, gamma=0.5)
    assert ingest.handle(batch(0, [1, 1, 1], [0, 0, 0]))[0]
    assert replay.inserted == 2  # the third waits for its successor
    np.testing.assert_allclose(replay.reward[:2], [1.5, 1.5])
    np.testing.assert_allclose(replay.discount[:2], [0.25, 0.25])
    ok, reply = ingest.handle(batch(0, [1, 1, 1], [0, 0, 0]))  # a resend: not again
    assert ok and decode(reply)["duplicate"] and replay.inserted == 2
    assert ingest.handle(batch(1, [2, 4], [1, 0], term=[1, 0]))[0]  # terminated at step 3
    np.testing.assert_allclose(replay.reward[2:4], [1 + 0.5 * 2, 2])
    np.testing.assert_allclose(replay.terminated[2:4], [1, 1])
    assert replay.inserted == 4
    assert ingest.handle(batch(0, [3], [0], incarnation="y"))[0]  # restart: x's step flushed
    assert replay.inserted == 5 and replay.reward[4] == 4 and replay.discount[4] == 0.5
    assert ingest.flush() == 1 and replay.inserted == 6  # the learner stops
    assert ingest.snapshot()["actors"]["a0"]["received"] == 6  # one-step steps, all in


def test_a_batch_that_overtook_an_earlier_one_waits_its_turn():
    replay = ReplayBuffer(100, OBS, gamma=0.5)
    ingest = Ingest(replay, OBS, n_step=3, gamma=0.5)
    assert ingest.handle(batch(0, [1, 2], [0, 0]))[0]
    ok, reply = ingest.handle(batch(2, [4], [0]))  # batch 1 is still on its way
    assert not ok and decode(reply, expect="resend")["expected"] == 1
    assert ingest.handle(batch(1, [8], [0]))[0] and ingest.handle(batch(2, [4], [0]))[0]
    ledger = ingest.snapshot()["actors"]["a0"]
    assert (ledger["received"], ledger["early"], ledger["gaps"], ledger["duplicates"]) == (
        4, 1, 0, 0,
    )  # fmt: skip
    assert replay.inserted == 2 and ingest.flush() == 2


def test_a_batch_refused_in_its_turn_uses_its_number_up():
    ingest = Ingest(ReplayBuffer(100, OBS), OBS, n_step=3)
    ok, reply = ingest.handle(batch(0, [1], [0], term=[1]))  # refused: terminated, not ended
    assert not ok and "also end its episode" in decode(reply, expect="error")["reason"]
    assert ingest.handle(batch(1, [2], [1]))[0]  # the next goes on, not told to wait
    ledger = ingest.snapshot()["actors"]["a0"]
    assert (ledger["refused"], ledger["received"], ledger["early"]) == (1, 1, 0)


def test_no_n_step_return_spans_a_sequence_gap():
    replay = ReplayBuffer(100, OBS, gamma=0.5)
    ingest = Ingest(replay, OBS, n_step=3, gamma=0.5)
    assert ingest.handle(batch(0, [1, 2], [0, 0]))[0]
    assert replay.inserted == 0
    ingest.stats.actors["a0"].unlogged_resume = True  # resumed without its log: 1 was lost
    assert ingest.handle(batch(2, [4], [0]))[0]
    assert ingest.snapshot()["actors"]["a0"]["lost"] == 1
    np.testing.assert_allclose(replay.reward[:2], [1 + 0.5 * 2, 2])  # stopped at the gap
    assert replay.inserted == 2 and ingest.flush() == 1 and replay.reward[2] == 4


@pytest.mark.parametrize(
    "end, term, reason",
    [
        (None, None, "needs episode_end"),
        ([0, 2], None, "episode_end must be"),
        ([0, 0], [0, 1], "terminated step must also end"),
    ],
)
def test_an_n_step_ingest_refuses_batches_without_clean_episode_ends(end, term, reason):
    replay = ReplayBuffer(100, OBS)
    ingest = Ingest(replay, OBS, n_step=3)
    ok, reply = ingest.handle(batch(0, [1, 1], end, term=term))
    assert not ok and reason in decode(reply)["reason"]
    assert replay.inserted == 0 and ingest.stats.rejected == 1


def test_n_step_config_is_checked():
    with pytest.raises(ValueError, match="n_step"):
        DDPGConfig(n_step=0)
