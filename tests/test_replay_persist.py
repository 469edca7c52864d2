"""The replay survives a restart: memory-mapped columns, the cursor in every
checkpoint, and the write-ahead log for what was acknowledged after it (without
the log, a kill -9 loses what arrived after the last checkpoint, and the
ledger counts it as the learner's loss)."""

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from curiosity_mapper.actors.sender import BatchBuilder
from curiosity_mapper.common.codec import decode
from curiosity_mapper.common.spec import EnvironmentSpec
from curiosity_mapper.learner.config import DDPGConfig, ReplayConfig
from curiosity_mapper.learner.learner import Learner, LearnerConfig
from curiosity_mapper.learner.replay import ReplayBuffer

SPEC = EnvironmentSpec(80)
BATCH = 32


def config(out, resume=False, persist=True, durable=True) -> LearnerConfig:
    return LearnerConfig(
        out=str(out),
        resume=resume,
        tensorboard=False,
        ddpg=DDPGConfig(hidden=16, n_step=1),
        replay=ReplayConfig(capacity=4096, min_size=10**9, persist=persist, durable=durable),
    )


def batches(actor: str, count: int, seed: int, first_seq: int = 0):
    """``count`` encoded batches whose observations are known from the seed."""
    rng = np.random.default_rng(seed)
    builder = BatchBuilder(actor, SPEC.obs_dim, BATCH, first_seq, SPEC.to_dict())
    builder.incarnation = f"{actor}-inc"
    out, obs = [], []
    for _ in range(count):
        for _ in range(BATCH):
            o = rng.normal(size=SPEC.obs_dim).astype(np.float32)
            obs.append(o)
            builder.add(o, rng.uniform(0, 1, 2), float(rng.normal()), o + 1, False, 0, False)
        out.append(builder.seal()[1])
    return out, np.array(obs)


KILLED = textwrap.dedent(
    """
    import os, signal, sys
    sys.path.insert(0, {tests!r})
    from test_replay_persist import SPEC, batches, config
    from curiosity_mapper.learner.learner import Learner

    learner = Learner(config({out!r}, durable={durable!r}), SPEC)
    sent, _ = batches("a0", 5, seed=1)
    for payload in sent[:3]:
        assert learner.ingest.handle(payload)[0]
    learner.checkpoint()
    for payload in sent[3:]:  # acknowledged after the checkpoint: only in the log
        assert learner.ingest.handle(payload)[0]
    learner.replay.flush()
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def killed(tmp_path, durable: bool) -> None:
    script = KILLED.format(tests=str(Path(__file__).parent), out=str(tmp_path), durable=durable)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()[-2000:]


@pytest.mark.integration
def test_a_learner_killed_with_minus_9_keeps_every_acknowledged_batch(tmp_path):
    killed(tmp_path, durable=True)
    _, expected = batches("a0", 6, seed=1)
    again = Learner(config(tmp_path, resume=True))
    replay = again.replay
    assert replay.size == replay.inserted == 5 * BATCH  # checkpoint + log: all 5 acked
    np.testing.assert_array_equal(replay.obs[: replay.size], expected[: 5 * BATCH])
    assert again.restored["from_checkpoint"] == 3 * BATCH
    assert again.restored["from_log"] == 2 * BATCH
    more, _ = batches("a0", 6, seed=1)
    assert decode(again.ingest.handle(more[4])[1], expect="ack")["duplicate"]  # a resend
    ok, reply = again.ingest.handle(more[5])
    assert ok and decode(reply, expect="ack")["received"] == 6 * BATCH
    ledger = again.ingest.snapshot()["actors"]["a0"]
    assert (ledger["gaps"], ledger["lost"]) == (0, 0)
    np.testing.assert_array_equal(replay.obs[: 6 * BATCH], expected)


@pytest.mark.integration
def test_without_the_log_a_kill_loses_what_came_after_the_checkpoint(tmp_path):
    killed(tmp_path, durable=False)
    _, expected = batches("a0", 5, seed=1)
    again = Learner(config(tmp_path, resume=True, durable=False))
    replay = again.replay
    assert replay.size == replay.inserted == 3 * BATCH  # what was in at the checkpoint
    np.testing.assert_array_equal(replay.obs[: replay.size], expected[: 3 * BATCH])
    np.testing.assert_array_equal(replay.next_obs[: replay.size], expected[: 3 * BATCH] + 1)
    # the actor goes on with batch 5 (3 and 4 were acked, then lost): the ledger
    # counts them as the learner's own loss, not as a gap on the wire
    more, obs6 = batches("a0", 6, seed=1)
    ok, reply = again.ingest.handle(more[5])
    assert ok and decode(reply, expect="ack")["received"] == 4 * BATCH
    ledger = again.ingest.snapshot()["actors"]["a0"]
    assert (ledger["gaps"], ledger["lost"]) == (0, 2)
    assert replay.size == 4 * BATCH
    np.testing.assert_array_equal(replay.obs[3 * BATCH : 4 * BATCH], obs6[5 * BATCH :])
    sample = replay.sample(8)  # sampling goes on from the restored buffer
    assert sample.obs.shape == (8, SPEC.obs_dim)


def test_the_replay_files_and_cursor_round_trip(tmp_path):
    buf = ReplayBuffer(100, 4, seed=2, folder=tmp_path)
    rng = np.random.default_rng(0)
    for _ in range(3):  # 150 inserted: the ring wrapped
        o = rng.normal(size=(50, 4)).astype(np.float32)
        buf.add_batch(o, np.zeros((50, 2)), np.ones(50), o, np.zeros(50))
    buf.flush()
    state = buf.state()
    again = ReplayBuffer(100, 4, seed=99, folder=tmp_path, reopen=True)
    again.restore(state)
    assert (again.size, again.inserted) == (100, 150)
    np.testing.assert_array_equal(again.obs, buf.obs)
    buf.rng.bit_generator.state = state["rng"]
    np.testing.assert_array_equal(again.sample(16).obs, buf.sample(16).obs)
    with pytest.raises(ValueError, match="another capacity or observation spec"):
        ReplayBuffer(100, 5, folder=tmp_path, reopen=True)


def test_without_persist_the_replay_stays_in_memory(tmp_path):
    learner = Learner(config(tmp_path, persist=False), SPEC)
    assert not learner.replay.persistent and not (tmp_path / "replay").exists()
    learner.checkpoint()
    again = Learner(config(tmp_path, resume=True, persist=False))
    assert again.replay.size == 0
