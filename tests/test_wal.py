"""The learner's write-ahead log: records round trip, a torn tail is cut off,
damage before the end is refused by name, and a resumed learner (also before
its first checkpoint) comes back with every batch it acknowledged."""

import logging
from dataclasses import replace

import numpy as np
import pytest

from curiosity_mapper.common.codec import decode
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.learner import wal
from curiosity_mapper.learner.ingest import ORIGIN_BITS
from curiosity_mapper.learner.learner import Learner
from tests.test_replay_persist import BATCH, SPEC, batches, config


def test_records_round_trip_across_segments(tmp_path):
    log = wal.WriteAheadLog(tmp_path, 0)
    log.append(b"first")
    log.sync()
    assert log.rotate() == 1
    log.append(b"second" * 100)
    log.append(b"")
    log.close()
    records, info = wal.recover(tmp_path, 0)
    assert [r for _, r in records] == [b"first", b"second" * 100, b""]
    assert (info["segments"], info["records"], info["torn"], info["next_segment"]) == (2, 3, "", 2)
    assert [p for _, p in wal.recover(tmp_path, 1)[0]] == [b"second" * 100, b""]


@pytest.mark.parametrize("cut", [1, 5, 9, 20])
def test_a_torn_last_record_is_dropped_with_a_warning_naming_the_file(tmp_path, caplog, cut):
    log = wal.WriteAheadLog(tmp_path, 0)
    for r in (b"a" * 30, b"b" * 30):
        log.append(r)
    log.close()
    path = wal.segment_path(tmp_path, 0)
    size = path.stat().st_size
    with open(path, "r+b") as fh:  # the kill came mid-append: part of the last record
        fh.truncate(size - cut)
    with caplog.at_level(logging.WARNING, logger="wal"):
        records, info = wal.recover(tmp_path, 0)
    assert [r for _, r in records] == [b"a" * 30]
    assert info["torn"] == str(path) and str(path) in caplog.text
    assert path.stat().st_size == size - (wal.RECORD.size + 30)  # cut at the last good record
    assert [r for _, r in wal.recover(tmp_path, 0)[0]] == [b"a" * 30]  # and stays readable


def test_a_damaged_record_before_the_end_is_refused_by_name(tmp_path):
    log = wal.WriteAheadLog(tmp_path, 0)
    for r in (b"a" * 30, b"b" * 30, b"c" * 30):
        log.append(r)
    log.close()
    path = wal.segment_path(tmp_path, 0)
    data = bytearray(path.read_bytes())
    data[wal.HEADER.size + wal.RECORD.size + 30 + wal.RECORD.size + 3] ^= 0xFF  # in record 1
    path.write_bytes(bytes(data))
    with pytest.raises(ConfigError, match=rf"{path}: record 1 .*checksum mismatch"):
        wal.recover(tmp_path, 0)


def test_a_torn_tail_of_an_older_segment_is_refused(tmp_path):
    log = wal.WriteAheadLog(tmp_path, 0)
    log.append(b"a" * 30)
    log.rotate()
    log.append(b"b" * 30)
    log.close()
    old = wal.segment_path(tmp_path, 0)
    with open(old, "r+b") as fh:
        fh.truncate(old.stat().st_size - 4)
    with pytest.raises(ConfigError, match=str(old)):
        wal.recover(tmp_path, 0)


def test_a_missing_segment_is_refused_by_name(tmp_path):
    log = wal.WriteAheadLog(tmp_path, 0)
    log.rotate()
    log.rotate()
    log.close()
    wal.segment_path(tmp_path, 1).unlink()
    with pytest.raises(ConfigError, match=r"wal_0000000001\.log: write-ahead log segment missing"):
        wal.recover(tmp_path, 0)


def ids(replay) -> set:
    return set(replay.origin[: replay.size].tolist())


def test_resume_before_the_first_checkpoint_restores_every_acked_batch(tmp_path):
    sent, obs = batches("a0", 4, seed=3)
    first = Learner(config(tmp_path), SPEC)
    for payload in sent:
        ok, reply = first.ingest.handle(payload)
        assert ok and not decode(reply, expect="ack")["duplicate"]
    # a kill -9: no checkpoint, no close; a new process resumes (the spec from the log)
    again = Learner(config(tmp_path, resume=True))
    assert again.spec == SPEC
    assert again.replay.size == 4 * BATCH
    np.testing.assert_array_equal(again.replay.obs[: 4 * BATCH], obs)
    assert ids(again.replay) == set(range(4 * BATCH))  # actor 0, steps 0..127
    assert again.restored["from_checkpoint"] == 0 and again.restored["from_log"] == 4 * BATCH
    assert again.ingest.snapshot()["actors"]["a0"]["received"] == 4 * BATCH
    assert again.summary()["restored"]["log_batches"] == 4


def test_resume_with_nothing_on_record_starts_empty(tmp_path):
    again = Learner(config(tmp_path, resume=True), SPEC)
    assert again.replay.size == 0 and again.restored["from_log"] == 0


def test_checkpoint_plus_log_brings_back_the_n_step_windows(tmp_path):
    cfg = config(tmp_path)
    cfg.ddpg = replace(cfg.ddpg, n_step=5)
    a0, _ = batches("a0", 3, seed=4)
    a1, _ = batches("a1", 3, seed=5)
    first = Learner(cfg, SPEC)
    for payload in (a0[0], a1[0], a0[1]):
        assert first.ingest.handle(payload)[0]
    first.checkpoint()  # 4 steps of each actor still wait in their n-step windows
    for payload in (a1[1], a0[2], a1[2]):
        assert first.ingest.handle(payload)[0]
    again = Learner(replace(cfg, resume=True))
    assert again.ingest.flush() == 8  # the waiting steps, acknowledged, are back
    assert again.replay.size == 6 * BATCH
    want = {o << ORIGIN_BITS | k for o in (0, 1) for k in range(3 * BATCH)}
    assert ids(again.replay) == want
    ledger = again.ingest.snapshot()["actors"]
    assert {a: d["received"] for a, d in ledger.items()} == {"a0": 3 * BATCH, "a1": 3 * BATCH}


def test_checkpoints_drop_the_segments_every_kept_one_covers(tmp_path):
    cfg = replace(config(tmp_path), checkpoint_keep=2)
    sent, _ = batches("a0", 4, seed=6)
    learner = Learner(cfg, SPEC)
    for payload in sent:
        learner.ingest.handle(payload)
        learner.checkpoint()
    assert [n for n, _ in wal.segments(tmp_path / wal.FOLDER)] == [3, 4]


def test_a_checkpoint_whose_log_is_gone_is_refused_by_name(tmp_path):
    sent, _ = batches("a0", 2, seed=7)
    learner = Learner(config(tmp_path), SPEC)
    learner.ingest.handle(sent[0])
    learner.checkpoint()
    learner.ingest.handle(sent[1])
    learner.close()
    wal.segment_path(tmp_path / wal.FOLDER, 1).unlink()
    with pytest.raises(ConfigError, match=r"wal_0000000001\.log: missing"):
        Learner(config(tmp_path, resume=True))


def test_a_fresh_start_on_a_logged_run_is_refused(tmp_path):
    sent, _ = batches("a0", 1, seed=8)
    Learner(config(tmp_path), SPEC).ingest.handle(sent[0])
    with pytest.raises(ConfigError, match="pass --resume"):
        Learner(config(tmp_path), SPEC)


def test_resume_refuses_when_every_checkpoint_is_unreadable(tmp_path):
    sent, _ = batches("a0", 1, seed=9)
    learner = Learner(config(tmp_path), SPEC)
    learner.ingest.handle(sent[0])
    path = learner.checkpoint()
    path.write_bytes(b"torn")
    with pytest.raises(ConfigError, match="no readable checkpoint"):
        Learner(config(tmp_path, resume=True))
