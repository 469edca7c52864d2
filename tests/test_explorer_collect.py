"""The explorer's data collection over Zenoh: the learner's books (leases,
durable shards, duplicates, refusals) and a real collector delivering a
real episode to a learner that comes up after it."""

from __future__ import annotations

import subprocess
import threading

import numpy as np
import pytest

from curiosity_mapper.actors.explorer_collector import Collector, LearnerGone, collect_episode
from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common.codec import decode, encode
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session
from curiosity_mapper.learner.explorer_shards import Job, ShardStore, serve_shards


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _samples(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(n)
    return {
        "fine": rng.integers(0, 3, (n, 64, 64), dtype=np.uint8),
        "coarse": rng.integers(0, 9, (n, 3, 40, 40), dtype=np.uint8),
        "phi": rng.random((n, 10), dtype=np.float32),
        "area": rng.random(n, dtype=np.float32) * 4,
        "replan": np.arange(n, dtype=np.int32) // 3,
    }


def _store(tmp_path, seeds=(7, 8, 9), **kw) -> ShardStore:
    jobs = [Job(s, "oracle" if i % 2 == 0 else "open") for i, s in enumerate(seeds)]
    return ShardStore(tmp_path / "data", jobs, tiny=1.0, decay=0.2, goal=0.95, **kw)


def test_flats_are_leased_once_and_a_lease_that_ran_out_goes_to_the_next_asker(tmp_path):
    clock = Clock()
    store = _store(tmp_path, lease_s=100.0, clock=clock)
    assert [store.next_job(w).seed for w in ("a/1", "b/1", "c/1")] == [7, 8, 9]
    assert store.next_job("d/1") is None  # all leased
    store.put(7, _samples(5))
    assert store.next_job("a/1") is None  # 7 is in, 8 and 9 are still leased
    assert store.next_job("b/1").seed == 8  # who asks again holds nothing any more
    clock.t = 150.0  # b and c died mid-episode
    again = [store.next_job("e/1").seed, store.next_job("f/1").seed]
    assert again == [8, 9] and store.stats()["reissued"] == 2


def test_the_lease_of_a_collector_whose_token_went_ends_at_once_after_the_grace(tmp_path):
    clock = Clock()
    store = _store(tmp_path, clock=clock)
    assert store.next_job("a/1").seed == 7 and store.next_job("b/1").seed == 8
    alive = {"b/1"}.__contains__  # a's process died: its token went
    assert store.release_gone(alive, grace_s=5.0) == []  # too young: its token may be on its way
    clock.t = 6.0
    assert store.release_gone(alive, grace_s=5.0) == [7]
    assert store.next_job("c/1").seed == 7 and store.stats()["released"] == 1


def test_a_shard_is_on_disk_whole_before_its_ack_and_a_second_copy_is_a_duplicate(tmp_path):
    store = _store(tmp_path)
    n, duplicate = store.put(8, _samples(6))
    assert (n, duplicate) == (6, False)
    path = tmp_path / "data" / "flat_8.npz"
    with np.load(path) as f:
        np.testing.assert_array_equal(f["fine"], _samples(6)["fine"])
        assert sorted(f) == ["area", "coarse", "fine", "phi", "replan"]
    assert not list((tmp_path / "data").glob("*.tmp"))
    stamp = path.stat().st_mtime_ns
    assert store.put(8, _samples(6)) == (6, True)  # an ack lost on the way back
    assert path.stat().st_mtime_ns == stamp and store.stats()["duplicates"] == 1
    # a learner restarted on the folder hands out only what is missing
    again = _store(tmp_path)
    assert again.left == 2 and {again.next_job("x/1").seed, again.next_job("y/1").seed} == {7, 9}


def test_bad_shards_are_refused_with_the_reason_and_their_flat_stays_to_do(tmp_path):
    store = _store(tmp_path)
    bad = _samples(4)
    bad["area"] = bad["area"][:3]
    ok, reply = store.handle(
        "shards",
        encode("explorer.shard", actor="a", incarnation="1", seed=7, driver="oracle", **bad),
    )
    assert not ok and "lengths differ" in decode(reply, expect="error")["reason"]
    ok, reply = store.handle(
        "shards",
        encode(
            "explorer.shard", actor="a", incarnation="1", seed=99, driver="oracle", **_samples(2)
        ),
    )
    assert not ok and "not a job" in decode(reply, expect="error")["reason"]
    ok, reply = store.handle("jobs", b"\x00garbage")
    assert not ok and decode(reply, expect="error")["reason"]
    assert store.left == 3 and store.stats()["refused"] == 3
    ok, reply = store.handle("jobs", encode("explorer.job_query", actor="a", incarnation="1"))
    job = decode(reply, expect="explorer.job")
    assert ok and (job["seed"], job["driver"], job["tiny"], job["goal"]) == (7, "oracle", 1.0, 0.95)


def test_a_collector_waits_for_the_learner_then_delivers_a_real_episode(tmp_path):
    ns, endpoint = "t-collect", f"tcp/127.0.0.1:{free_tcp_port()}"
    store = _store(tmp_path, seeds=(1001,))
    stop, result = threading.Event(), {}
    with open_session(ZenohOptions(connect=[endpoint], mode="peer", namespace=ns)) as client:
        collector = Collector(client, ns, "c0", "inc1", patience=60.0)
        thread = threading.Thread(target=lambda: result.update(collector.run(stop)))
        thread.start()  # no learner yet: it asks again
        threading.Event().wait(1.5)
        with open_session(ZenohOptions(listen=[endpoint], namespace=ns)) as server:
            serving = threading.Thread(target=serve_shards, args=(server, ns, store, stop))
            serving.start()
            thread.join(timeout=120)
            stop.set()
            serving.join(timeout=5)
    assert not thread.is_alive() and result["episodes"] == 1 and result["resends"] >= 1
    assert store.finished() and store.stats()["received"] == 1
    with np.load(tmp_path / "data" / "flat_1001.npz") as f:
        want = collect_episode(1001, "oracle", 1.0, 0.2, 0.95)  # deterministic: the same
        for k, v in want.items():
            np.testing.assert_array_equal(f[k], v, err_msg=k)
    assert result["samples"] == len(want["area"]) > 0


def test_a_collector_with_no_learner_gives_up_after_its_patience():
    ns, endpoint = "t-collect-gone", f"tcp/127.0.0.1:{free_tcp_port()}"
    with (
        open_session(ZenohOptions(listen=[endpoint], namespace=ns)) as session,
        pytest.raises(LearnerGone, match="no explorer learner answered"),
    ):
        Collector(session, ns, "c0", "inc1", patience=1.0).run(threading.Event())


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (("explorer-actor", "--patience", "0"), "--patience"),
        (("train-explorer", "--actors", "0"), "run.listen"),
        (("explorer-actor", "--id", "a b"), "bad actor id"),
    ],
)
def test_bad_collection_settings_are_refused(argv, says):
    done = subprocess.run(cli_argv(*argv), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and says in done.stderr, done.stderr
