"""The explorer's data collection over Zenoh: the learner's books (leases,
durable shards, duplicates, refusals) and a real collector delivering a
real episode, in parts, to a learner that comes up after it; and how each
side fails: a collector that dies, a disk that is full, a learner that
refuses or is not there."""

from __future__ import annotations

import subprocess
import threading
import time

import numpy as np
import pytest
import zenoh

from curiosity_mapper.actors import explorer_collector
from curiosity_mapper.actors.explorer_collector import (
    Collector,
    LearnerGone,
    collect_episode,
    run_collector,
)
from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common import keys, presence
from curiosity_mapper.common.codec import CodecError, decode, encode, error_payload
from curiosity_mapper.common.errors import ConfigError, CuriosityMapperError
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session
from curiosity_mapper.explorer_train import local_endpoint, resolve
from curiosity_mapper.learner import explorer_shards
from curiosity_mapper.learner.explorer_shards import Job, ShardStore, serve_shards

SETTINGS = {"tiny": 1.0, "decay": 0.2, "goal": 0.95, "merge": 1, "poses": "truth"}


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


def _shard(seed: int, arrays, part: int = 0, parts: int = 1, **over) -> bytes:
    fields = {"actor": "a", "incarnation": "1", "seed": seed, "driver": "oracle", **SETTINGS}
    return encode("explorer.shard", **{**fields, **over}, part=part, parts=parts, **arrays)


def _store(tmp_path, seeds=(7, 8, 9), **kw) -> ShardStore:
    jobs = [Job(s, "oracle" if i % 2 == 0 else "open") for i, s in enumerate(seeds)]
    return ShardStore(tmp_path / "data", jobs, tiny=1.0, decay=0.2, goal=0.95, **kw)


def test_flats_are_leased_once_and_a_lease_that_ran_out_goes_to_the_next_asker(tmp_path):
    clock = Clock()
    store = _store(tmp_path, lease_s=100.0, clock=clock)
    assert [store.next_job(w).seed for w in ("a/1", "b/1", "c/1")] == [7, 8, 9]
    assert store.next_job("d/1") is None  # all leased
    assert store.put(7, _samples(5))[0]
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
    assert store.put(8, _samples(6)) == (True, [], 6, False)
    path = tmp_path / "data" / "flat_8.npz"
    with np.load(path) as f:
        np.testing.assert_array_equal(f["fine"], _samples(6)["fine"])
        assert sorted(f) == ["area", "coarse", "fine", "phi", "replan"]
    assert not list((tmp_path / "data").glob("*.tmp"))
    stamp = path.stat().st_mtime_ns
    assert store.put(8, _samples(6)) == (True, [], 0, True)  # an ack lost on the way back
    assert path.stat().st_mtime_ns == stamp and store.stats()["duplicates"] == 1
    # a learner restarted on the folder hands out only what is missing
    again = _store(tmp_path)
    assert again.left == 2 and {again.next_job("x/1").seed, again.next_job("y/1").seed} == {7, 9}


def test_a_shard_in_parts_is_stored_once_all_are_in_and_missing_parts_are_named(tmp_path):
    store = _store(tmp_path)
    whole = _samples(7)
    part = [{k: v[a:b] for k, v in whole.items()} for a, b in ((0, 3), (3, 6), (6, 7))]
    assert store.put(9, part[2], 2, 3) == (False, [0, 1], 0, False)
    assert not (tmp_path / "data" / "flat_9.npz").exists()  # nothing on disk before the last
    assert store.put(9, part[0], 0, 3)[:2] == (False, [1])
    assert store.put(9, part[1], 1, 3) == (True, [], 7, False)
    with np.load(tmp_path / "data" / "flat_9.npz") as f:
        for k, v in whole.items():
            np.testing.assert_array_equal(f[k], v, err_msg=k)  # in the parts' order
    ok, reply = store.handle("shards", _shard(7, part[0], 0, 2))
    ack = decode(reply, expect="explorer.shard_ack")
    assert ok and not ack["stored"] and ack["missing"] == [1] and ack["left"] == 2


def test_bad_shards_are_refused_with_the_reason_and_their_flat_stays_to_do(tmp_path):
    store = _store(tmp_path)
    bad = _samples(4)
    bad["area"] = bad["area"][:3]
    cases = [
        (_shard(7, bad), "lengths differ"),
        (_shard(99, _samples(2)), "not a job"),
        (_shard(7, _samples(2), driver="open"), "this run's job is oracle"),
        (_shard(7, _samples(2), tiny=0.5), "this run's job is oracle"),
        (_shard(7, _samples(2), poses="rbpf"), "this run's job is oracle"),
        (_shard(7, _samples(2), part=2, parts=2), "part 2 of 2"),
    ]
    for payload, says in cases:
        ok, reply = store.handle("shards", payload)
        assert not ok and says in decode(reply, expect="error")["reason"], says
    ok, reply = store.handle("jobs", b"\x00garbage")
    assert not ok and decode(reply, expect="error")["reason"]
    assert store.left == 3 and store.stats()["refused"] == len(cases) + 1
    ok, reply = store.handle("jobs", encode("explorer.job_query", actor="a", incarnation="1"))
    job = decode(reply, expect="explorer.job")
    assert ok and (job["seed"], job["driver"], job["tiny"], job["goal"]) == (7, "oracle", 1.0, 0.95)


def test_a_message_over_the_limit_is_refused_at_its_sender(monkeypatch):
    from curiosity_mapper.common import codec

    monkeypatch.setattr(codec, "MAX_MESSAGE_BYTES", 100_000)
    with pytest.raises(CodecError, match="exceed"):
        _shard(7, _samples(20))


def _serving(tmp_path, ns: str, endpoint: str, grace_s: float = 10.0, **kw):
    store = _store(tmp_path, **kw)
    stop = threading.Event()
    server = open_session(ZenohOptions(listen=[endpoint], namespace=ns))
    thread = threading.Thread(target=serve_shards, args=(server, ns, store, stop, grace_s))
    thread.start()
    return store, stop, server, thread


def _replies(session, key: str, payload: bytes, timeout: float = 8.0) -> list:
    """The replies to one query, asked again while none came: a session that
    has just connected may not have the route to a queryable yet."""
    deadline = time.monotonic() + 15.0
    while True:
        replies = list(session.get(key, payload=payload, timeout=timeout))
        if replies or time.monotonic() > deadline:
            return replies
        time.sleep(0.2)


def _stop(stop, thread, server) -> None:
    stop.set()
    thread.join(timeout=5)
    server.close()


def test_each_query_gets_one_answer_at_once_not_at_its_timeout(tmp_path):
    # A zenoh query's final reply goes when the Query is dropped: a loop that
    # kept it left every shard waiting out its timeout (60 s), then an error.
    ns, endpoint = "t-answer", f"tcp/127.0.0.1:{free_tcp_port()}"
    store, stop, server, thread = _serving(tmp_path, ns, endpoint)
    try:
        with open_session(ZenohOptions(connect=[endpoint], namespace=ns)) as client:
            for payload in (_shard(7, _samples(3)), _shard(8, _samples(2), driver="open")):
                t0 = time.monotonic()
                replies = _replies(client, keys.explorer_shards(ns), payload)
                assert len(replies) == 1 and replies[0].ok is not None  # no Timeout error
                assert time.monotonic() - t0 < 8.0  # answered, not timed out
                assert decode(replies[0].ok.payload, expect="explorer.shard_ack")["stored"]
    finally:
        _stop(stop, thread, server)
    assert store.left == 1


def test_a_collector_whose_token_goes_loses_its_lease_over_the_wire(tmp_path):
    ns, endpoint = "t-gone", f"tcp/127.0.0.1:{free_tcp_port()}"
    store, stop, server, thread = _serving(tmp_path, ns, endpoint, grace_s=0.3)
    try:
        client = open_session(ZenohOptions(connect=[endpoint], namespace=ns))
        _token, incarnation = presence.claim(client, ns, "actor", "c0")
        ask = encode("explorer.job_query", actor="c0", incarnation=incarnation)
        (reply,) = _replies(client, keys.explorer_jobs(ns), ask)
        assert decode(reply.ok.payload, expect="explorer.job")["seed"] == 7
        threading.Event().wait(2.0)
        assert list(store.leases) == [7]  # alive: kept past the grace
        client.close()  # the process is gone: so is its token
        for _ in range(50):
            if not store.leases:
                break
            threading.Event().wait(0.2)
        assert not store.leases and store.stats()["released"] == 1
    finally:
        _stop(stop, thread, server)


def test_a_shard_that_cannot_be_written_stops_the_serving_and_says_why(tmp_path, monkeypatch):
    def full_disk(path, arrays):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(explorer_shards, "write_durably", full_disk)
    ns, endpoint = "t-full", f"tcp/127.0.0.1:{free_tcp_port()}"
    store, stop, server, thread = _serving(tmp_path, ns, endpoint)
    try:
        with open_session(ZenohOptions(connect=[endpoint], namespace=ns)) as client:
            deadline = time.monotonic() + 15.0  # asked again until it reached the server
            while thread.is_alive() and time.monotonic() < deadline:
                list(
                    client.get(keys.explorer_shards(ns), payload=_shard(7, _samples(3)), timeout=2)
                )
                thread.join(timeout=0.5)
        thread.join(timeout=5)
        assert not thread.is_alive() and isinstance(store.failure, OSError)
        assert store.left == 3  # not taken: the collector keeps it
    finally:
        _stop(stop, thread, server)


def test_a_collector_waits_for_the_learner_then_delivers_a_real_episode(tmp_path, monkeypatch):
    monkeypatch.setattr(explorer_collector, "PART_SAMPLES", 500)  # 1347 samples: three parts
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


def test_an_rbpf_job_is_driven_and_cut_on_the_filters_map():
    """``data.poses = rbpf``: the episode maps with the RBPF, so the crops are
    the filter's map (what the explorer meets under test), and the labels the
    true world's; deterministic, like a known-pose episode."""
    from curiosity_mapper.wiring import in_process_pose_source

    with pytest.raises(ValueError, match="no such pose source"):
        collect_episode(1003, "open", 1.0, 0.2, 0.5, merge=2, poses="rbpf")
    runs = [
        collect_episode(1003, "open", 1.0, 0.2, 0.5, 2, "rbpf", in_process_pose_source("rbpf"))
        for _ in range(2)
    ]
    truth = collect_episode(1003, "open", 1.0, 0.2, 0.5, merge=2)  # to half the map: short
    for k in runs[0]:
        np.testing.assert_array_equal(runs[0][k], runs[1][k], err_msg=k)
    assert len(runs[0]["area"]) > 0 and runs[0]["fine"].shape[1:] == truth["fine"].shape[1:]
    assert len(runs[0]["area"]) != len(truth["area"]) or (runs[0]["fine"] != truth["fine"]).any()
    collector = Collector(None, "ns", "c0", "inc1", patience=5.0)  # known poses only
    job = encode("explorer.job", seed=1003, driver="open", **{**SETTINGS, "poses": "rbpf"})
    collector._ask = lambda *a, **k: decode(job, expect="explorer.job")
    with pytest.raises(CuriosityMapperError, match="known poses only"):
        collector.run(threading.Event())


def test_a_collector_with_no_learner_gives_up_after_its_patience():
    ns, endpoint = "t-collect-gone", f"tcp/127.0.0.1:{free_tcp_port()}"
    with (
        open_session(ZenohOptions(listen=[endpoint], namespace=ns)) as session,
        pytest.raises(LearnerGone, match="no explorer learner answered"),
    ):
        Collector(session, ns, "c0", "inc1", patience=1.0).run(threading.Event())
    # nothing listens there at all: the connect itself gives up
    nowhere = ZenohOptions(connect=[f"tcp/127.0.0.1:{free_tcp_port()}"], namespace=ns)
    with pytest.raises(LearnerGone, match="could not reach"):
        run_collector(nowhere, "c0", threading.Event(), patience=1.5)


def test_the_learners_refusal_ends_the_collector_with_its_reason():
    ns, endpoint = "t-refuse", f"tcp/127.0.0.1:{free_tcp_port()}"
    with open_session(ZenohOptions(listen=[endpoint], namespace=ns)) as server:
        refuse = server.declare_queryable(
            keys.explorer_jobs(ns), lambda q: q.reply_err(error_payload("not this run's flats"))
        )
        with (
            open_session(ZenohOptions(connect=[endpoint], namespace=ns)) as client,
            pytest.raises(CuriosityMapperError, match="not this run's flats"),
        ):
            Collector(client, ns, "c0", "inc1", patience=10.0).run(threading.Event())
        refuse.undeclare()


def test_listen_endpoints_are_checked_and_local_collectors_reach_them():
    assert local_endpoint("tcp/0.0.0.0:7450") == "tcp/127.0.0.1:7450"
    assert local_endpoint("tcp/192.168.1.10:7450") == "tcp/192.168.1.10:7450"
    assert local_endpoint("tls/0.0.0.0:7450") == "tls/127.0.0.1:7450"
    for bad in ("tcp/0.0.0.0", "0.0.0.0:7450", "tcp/host:0", "udp/host:7450"):
        with pytest.raises(ConfigError, match="tcp/HOST:PORT"):
            resolve("explorer", [f"run.listen={bad}"])


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (("explorer-actor", "--patience", "0"), "--patience"),
        (("train-explorer", "--actors", "0"), "run.listen"),
        (("explorer-actor", "--id", "a b"), "bad actor id"),
        (("train-explorer", "--listen", "tcp/0.0.0.0"), "tcp/HOST:PORT"),
        (("train-explorer", "--connect", "tcp/host:99999"), "tcp/HOST:PORT"),
        (("train-explorer", "--zenoh-config", "no/such.json5"), "no such file"),
        (
            ("train-explorer", "--listen", "tcp/127.0.0.1:7450", "--connect", "tcp/r:7447"),
            "together",
        ),
    ],
)
def test_bad_collection_settings_are_refused(argv, says):
    done = subprocess.run(cli_argv(*argv), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and says in done.stderr, done.stderr


def _login(tmp_path, user: str) -> str:
    path = tmp_path / f"client-{user}.json5"
    path.write_text(
        '{ mode: "client", transport: { auth: { usrpwd: '
        f'{{ user: "{user}", password: "change-me-{user}" }} }} }} }}'
    )
    return str(path)


def _auth_router(endpoint: str) -> zenoh.Config:
    """The shipped access-controlled router (namespace lab1) on ``endpoint``."""
    conf = zenoh.Config.from_file("deploy/zenoh/router-auth.json5")
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", f'["{endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


@pytest.mark.integration
def test_through_an_access_controlled_router_only_collectors_get_flats(tmp_path):
    # the shipped router-auth.json5 (namespace lab1): the learner login serves the
    # explorer's keys, the actor login asks them, a monitor login gets nothing
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    router_conf = _auth_router(endpoint)
    store, stop = _store(tmp_path), threading.Event()

    def session(user: str):
        return open_session(
            ZenohOptions(connect=[endpoint], namespace="lab1", config_file=_login(tmp_path, user))
        )

    with zenoh.open(router_conf), session("learner") as learner:
        thread = threading.Thread(target=serve_shards, args=(learner, "lab1", store, stop))
        thread.start()
        try:
            with session("actor") as actor, session("monitor") as monitor:
                ask = encode("explorer.job_query", actor="a0", incarnation="1")
                (reply,) = _replies(actor, keys.explorer_jobs("lab1"), ask)
                assert decode(reply.ok.payload, expect="explorer.job")["seed"] == 7
                # the router has the learner's queryable now (the actor's ask went
                # through it): what stops the monitor's is the access control
                ask = encode("explorer.job_query", actor="m0", incarnation="1")
                for _ in range(3):
                    got = list(monitor.get(keys.explorer_jobs("lab1"), payload=ask, timeout=2))
                    assert not [r for r in got if r.ok is not None]
        finally:
            stop.set()
            thread.join(timeout=5)
    assert list(store.leases) == [7]  # the monitor's asks leased nothing


@pytest.mark.integration
def test_train_explorer_collects_through_a_router_with_logins(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    router_conf = _auth_router(endpoint)
    argv = cli_argv(
        "train-explorer", "--out", str(tmp_path / "run"), "--connect", endpoint,
        "--namespace", "lab1", "--zenoh-config", _login(tmp_path, "learner"),
        "--actors", "1", "--actor-zenoh-config", "deploy/zenoh/client-actor.json5",
        "--set", "data.flats=2", "--set", "model.epochs=1", "--set", "validation.flats=0",
        "--set", "model.threads=1", "--json",
    )  # fmt: skip
    with zenoh.open(router_conf):
        done = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "joined " + endpoint in done.stderr and "collected 2/2" in done.stderr
    assert len(list((tmp_path / "run" / "data").glob("flat_*.npz"))) == 2


def test_a_run_whose_local_collectors_all_fail_stops_with_their_log(tmp_path):
    broken = tmp_path / "broken.json5"
    broken.write_text("{ mode: 42 }")  # the collectors cannot even open a session
    argv = cli_argv(
        "train-explorer", "--out", str(tmp_path / "run"), "--actors", "1",
        "--listen", f"tcp/127.0.0.1:{free_tcp_port()}", "--actor-zenoh-config", str(broken),
        "--set", "data.flats=2", "--set", "validation.flats=0",
    )  # fmt: skip
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode != 0 and "every local explorer-actor exited" in done.stderr
    assert "collector0's log ends" in done.stderr, done.stderr


def test_a_router_that_is_not_up_is_said_not_a_traceback(tmp_path, monkeypatch):
    from curiosity_mapper import explorer_train
    from curiosity_mapper.common.errors import RunFailed

    monkeypatch.setattr(explorer_train, "CONNECT_TIMEOUT_S", 1.5)
    nowhere = f"tcp/127.0.0.1:{free_tcp_port()}"
    cfg, _ = resolve(
        "explorer",
        [f"run.out={tmp_path / 'run'}", f"run.connect={nowhere}", "run.actors=0", "data.flats=2"],
    )
    with pytest.raises(RunFailed, match=f"could not join {nowhere} in 2 s"):
        explorer_train.collect(cfg, lambda line: None)


class _Answers:
    """A learner that answers each shard part from a script of acks."""

    def __init__(self, acks) -> None:
        self.acks, self.sent = list(acks), []

    def __call__(self, key, payload, timeout, stop, expect):
        msg = decode(payload, expect="explorer.shard")
        self.sent.append(msg["part"])
        return decode(self.acks.pop(0), expect=expect)


def _ack(stored: bool, missing=()) -> bytes:
    return encode(
        "explorer.shard_ack", seed=7, stored=stored, missing=list(missing),
        samples=0, duplicate=False, left=1,
    )  # fmt: skip


def test_a_collector_sends_again_the_parts_a_restarted_learner_lacks(monkeypatch):
    monkeypatch.setattr(explorer_collector, "PART_SAMPLES", 2)
    collector = Collector(None, "ns", "c0", "inc1", patience=5.0)
    job = {"seed": 7, "driver": "oracle", **SETTINGS}
    # parts 0, 1, 2; the learner restarted after part 0: it asks for 0 again
    learner = _Answers([_ack(False, [1, 2]), _ack(False, [0, 2]), _ack(False, [0]), _ack(True)])
    monkeypatch.setattr(collector, "_ask", learner)
    assert collector._deliver(job, _samples(5), threading.Event())["stored"]
    assert learner.sent == [0, 1, 2, 0]
    # a learner that never stores it: the collector stops with the reason
    never = _Answers([_ack(False, [0, 1, 2])] * 9)
    monkeypatch.setattr(collector, "_ask", never)
    with pytest.raises(CuriosityMapperError, match="never stored"):
        collector._deliver(job, _samples(5), threading.Event())
