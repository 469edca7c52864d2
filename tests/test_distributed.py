"""The system as a user runs it: separate processes over real Zenoh on loopback."""

import json
import signal
import subprocess
import threading
import time

import numpy as np
import pytest
import zenoh

from curiosity_mapper.actors.sender import TransitionSender
from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import decode, encode
from curiosity_mapper.common.runs import read_episodes
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session
from curiosity_mapper.learner.ingest import Ingest
from curiosity_mapper.learner.replay import ReplayBuffer

SMALL = [
    "--set=learner.ddpg.hidden=32",
    "--set=learner.replay.min_size=50",
    "--set=learner.publish_every=5",
    "--set=learner.checkpoint_every=50",
    "--set=learner.tensorboard=false",
    "--set=slam.rbpf.particles=10",
]


def train(out, *extra, timeout=400):
    proc = subprocess.run(
        cli_argv(
            "train",
            "--local",
            "--actors",
            "2",
            "--out",
            str(out),
            "--json",
            "--quiet",
            *SMALL,
            *extra,
        ),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.integration
@pytest.mark.slow
def test_two_actors_learner_and_slam_train_and_resume(tmp_path):
    # n-step returns on: the learner refuses any batch without clean episode ends
    first = train(tmp_path, "--steps", "300", "--set=ddpg.n_step=3")
    per_actor = first["per_actor_transitions"]
    assert set(per_actor) == {"actor0", "actor1"} and min(per_actor.values()) > 0
    # env_steps as the actors counted them (their reports), transitions as the learner did
    assert first["env_steps"] == first["transitions_received"] == 300  # exact shares, none lost
    assert first["per_actor_env_steps"] == per_actor and first["actors_reported"] == 2
    assert first["rejected"] == 0 and first["gaps"] == 0
    assert first["learner_updates"] > 0 and first["policy_version"] > 0
    # weights reached both actors: the versions they acted with moved past 0
    assert min(first["per_actor_policy_version"].values()) > 0
    assert set(first["pids"]) >= {"learner", "slam", "actors"} and len(first["pids"]["actors"]) == 2
    assert all(code == 0 for code in first["exit_codes"].values())
    assert (tmp_path / "episodes.csv").is_file() and (tmp_path / "metrics.csv").is_file()

    # The resumed run with the frontier guide driving after 3 actions of any gain
    # below 100 % (episodes cut at 40 actions, so some end within the budget): it
    # plans on the remote SLAM service's map, its episodes are on record as guided.
    guide = [
        "--set=guide.kind=frontier",
        "--set=guide.patience=3",
        "--set=guide.min_gain=1.0",
        "--set=guide.until_version=100000",
        "--set=max_actions=40",
    ]
    second = train(tmp_path, "--steps", "120", "--resume", "--set=noise.kind=ou", *guide)
    assert second["policy_version"] > first["policy_version"]
    rows = read_episodes(tmp_path / "episodes.csv")
    assert sum(r["guided_actions"] for r in rows) > 0 and second["guided_episodes"] > 0
    assert second["learner_updates"] > first["learner_updates"]
    assert second["checkpoint"] != first["checkpoint"]
    # each launch is on record with the exploration its actors used
    launches = [json.loads(line) for line in (tmp_path / "launches.jsonl").read_text().splitlines()]
    assert [rec["actor_config"]["noise"]["kind"] for rec in launches] == ["param", "ou"]
    # the resumed sitting's configuration says so, and every role started from it
    assert [rec["config"]["learner"]["resume"] for rec in launches] == [False, True]
    assert len(launches[1]["argv"]) == 5 and "--config" in launches[1]["argv"]["learner"]
    # the second sitting's actors have seeds of their own (new flats, starts, noise)
    seeds = [rec["argv"]["actor1"][rec["argv"]["actor1"].index("--seed") + 1] for rec in launches]
    assert seeds == ["1", "1000001"]


@pytest.fixture
def ingest_service():
    """An Ingest behind a queryable that loses the replies to the first sends."""
    port = free_tcp_port()
    endpoint, ns = f"tcp/127.0.0.1:{port}", f"ing{port}"
    replay = ReplayBuffer(10_000, 87)
    ingest = Ingest(replay, 87)
    lost = {"left": 3}
    lock = threading.Lock()

    def on_query(query):
        ok, reply = ingest.handle(query.payload.to_bytes())
        with lock:
            if lost["left"] > 0:
                lost["left"] -= 1
                return  # inserted, but the ack never reaches the actor
        query.reply(query.key_expr, reply) if ok else query.reply_err(reply)

    with open_session(ZenohOptions(listen=[endpoint], namespace=ns)) as server:
        q = server.declare_queryable(keys.learner_ingest(ns), on_query)
        yield endpoint, ns, replay, ingest
        q.undeclare()


@pytest.mark.integration
def test_lost_acks_are_resent_and_never_inserted_twice(ingest_service):
    endpoint, ns, replay, ingest = ingest_service
    with open_session(ZenohOptions(connect=[endpoint], namespace=ns)) as s:
        sender = TransitionSender(s, ns, "a0", 87, batch_size=10, ack_timeout=0.5)
        for i in range(95):
            obs = np.full(87, i, np.float32)
            sender.add(obs, np.zeros(2), float(i), obs, i % 40 == 39, policy_version=1)
        sender.add_episode(
            {
                "actor": "a0",
                "episode": 1,
                "completeness": 0.5,
                "actions": 40,
                "length_m": 3.0,
                "return": 1.0,
                "crashed": False,
                "policy_version": 1,
                "world": "env1",
                "start": 0,
                "env_steps": 95,
            }
        )
        assert sender.close(timeout=30)
    assert sender.stats.resends >= 1
    assert replay.inserted == 95  # each transition exactly once
    assert sorted(replay.reward[:95].tolist()) == [float(i) for i in range(95)]
    ledger = ingest.snapshot()["actors"]["a0"]
    assert ledger["duplicates"] >= 1 and ledger["gaps"] == 0
    assert len(ingest.take_episodes()) == 1


@pytest.mark.integration
def test_drain_waits_for_a_learner_that_paces_its_acks():
    """Acks held back 0.3 s each: 12 batches need ~4 s, far past a 1 s drain
    timeout, yet every transition arrives because acks keep coming."""
    port = free_tcp_port()
    endpoint, ns = f"tcp/127.0.0.1:{port}", f"pace{port}"
    replay = ReplayBuffer(10_000, 87)
    ingest = Ingest(replay, 87)
    pending = []
    lock = threading.Lock()

    def on_query(query):
        with lock:
            pending.append((time.monotonic() + 0.3 * (len(pending) + 1), query))

    def answer(stop):
        while not stop.is_set():
            with lock:
                now = time.monotonic()
                due = [item for item in pending if item[0] <= now]
                pending[:] = [item for item in pending if item[0] > now]
            while due:
                _, q = due.pop()
                ok, reply = ingest.handle(q.payload.to_bytes())
                q.reply(q.key_expr, reply)
                del q  # dropping the query finalizes it: the reply is delivered
            time.sleep(0.01)

    stop = threading.Event()
    with open_session(ZenohOptions(listen=[endpoint], namespace=ns)) as server:
        q = server.declare_queryable(keys.learner_ingest(ns), on_query)
        t = threading.Thread(target=answer, args=(stop,), daemon=True)
        t.start()
        with open_session(ZenohOptions(connect=[endpoint], namespace=ns)) as s:
            sender = TransitionSender(s, ns, "a0", 87, batch_size=10, window=1, ack_timeout=20)
            for i in range(120):
                obs = np.zeros(87, np.float32)
                sender.add(obs, np.zeros(2), float(i), obs, False, policy_version=0)
            assert sender.close(timeout=1.0)
        stop.set()
        q.undeclare()
    assert replay.inserted == 120 and sender.stats.acked_transitions == 120


def test_a_restarted_actor_with_the_same_id_is_accepted():
    replay = ReplayBuffer(100, 87)
    ingest = Ingest(replay, 87)

    def batch(incarnation, seq):
        obs = np.zeros((2, 87), np.float32)
        return encode(
            "transitions",
            actor="a0",
            incarnation=incarnation,
            seq=seq,
            policy_version=0,
            obs=obs,
            action=np.zeros((2, 2)),
            reward=np.zeros(2),
            next_obs=obs,
            terminated=np.zeros(2),
        )

    for seq in range(3):
        assert ingest.handle(batch("first", seq))[0]
    ok, reply = ingest.handle(batch("second", 0))  # new process, numbering from 0
    assert ok and not decode(reply)["duplicate"] and replay.inserted == 8


@pytest.mark.parametrize(
    "change, reason",
    [
        (dict(obs=np.zeros((2, 80), np.float32)), "observations must be"),
        (dict(terminated=np.array([0.0, 0.5])), "terminated must be 0 or 1"),
        (dict(action=np.zeros((3, 2))), "actions must be"),
        (dict(seq=-1), "negative sequence"),
        (dict(actor="bad/id"), "bad actor id"),
        (dict(episodes=[{"actor": "a0"}]), "missing field"),
    ],
)
def test_ingest_refuses_bad_batches_and_leaves_replay_alone(change, reason):
    replay = ReplayBuffer(100, 87)
    ingest = Ingest(replay, 87)
    obs = np.zeros((2, 87), np.float32)
    fields = dict(
        actor="a0",
        incarnation="x",
        seq=0,
        policy_version=0,
        obs=obs,
        action=np.zeros((2, 2)),
        reward=np.zeros(2),
        next_obs=obs,
        terminated=np.zeros(2),
    )
    fields.update(change)
    ok, reply = ingest.handle(encode("transitions", **fields))
    assert not ok and reason in decode(reply)["reason"]
    assert replay.inserted == 0 and ingest.stats.rejected == 1


def test_a_leaving_actor_is_not_paced_but_a_new_incarnation_is():
    replay = ReplayBuffer(100, 87)
    ingest = Ingest(replay, 87)
    held = []
    obs = np.zeros((2, 87), np.float32)

    def batch(seq, incarnation="x"):
        return encode(
            "transitions",
            actor="a0",
            incarnation=incarnation,
            seq=seq,
            policy_version=0,
            obs=obs,
            action=np.zeros((2, 2)),
            reward=np.zeros(2),
            next_obs=obs,
            terminated=np.zeros(2),
        )

    assert ingest.handle(batch(0), lambda: held.append(0))[0]
    ok, reply = ingest.handle(encode("leaving", actor="a0", incarnation="x"))
    assert ok and decode(reply, expect="ok")["detail"] == "a0 flushing"
    assert ingest.handle(batch(1), lambda: held.append(1))[0]  # flushed without a hold
    assert ingest.handle(batch(0, "y"), lambda: held.append(2))[0]  # a restart is paced again
    assert held == [0, 2] and replay.inserted == 6


@pytest.mark.integration
def test_actor_waits_for_a_learner_and_says_so(tmp_path):
    port = free_tcp_port()
    proc = subprocess.run(
        cli_argv(
            "actor",
            "--listen",
            f"tcp/127.0.0.1:{port}",
            "--namespace",
            f"lonely{port}",
            "--weights-timeout",
            "2",
            "--slam",
            "truth",
        ),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode != 0 and "no weights from a learner" in proc.stderr


def interrupted_while_waiting(argv, waiting: str) -> str:
    """Start ``argv``, SIGINT it once its log says ``waiting``; it must exit 0
    well inside its wait. Returns the rest of its log."""
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for line in proc.stderr:
        if waiting in line:
            break
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=30) == 0
    assert time.monotonic() - t0 < 15
    return proc.stderr.read()


@pytest.mark.integration
def test_an_actor_waiting_for_a_learner_stops_when_told(tmp_path):
    """SIGINT while it waits for the first weights ends the actor now, cleanly,
    not when its 120 s wait runs out."""
    port = free_tcp_port()
    argv = cli_argv(
        "actor",
        "--listen",
        f"tcp/127.0.0.1:{port}",
        "--namespace",
        f"waiting{port}",
        "--weights-timeout",
        "120",
        "--slam",
        "truth",
    )
    assert "'env_steps': 0" in interrupted_while_waiting(argv, "waiting for weights")


@pytest.mark.integration
def test_weights_reach_a_subscriber_newest_only():
    from curiosity_mapper.actors.weights import WeightReceiver
    from curiosity_mapper.common.codec import pack_weights
    from curiosity_mapper.common.policy import Actor, LocalPolicy
    from curiosity_mapper.common.spec import EnvironmentSpec

    port = free_tcp_port()
    endpoint, ns = f"tcp/127.0.0.1:{port}", f"w{port}"
    actor = Actor(87, 16, 3, EnvironmentSpec(80).scale())
    flat, spec = pack_weights({k: v.numpy() for k, v in actor.state_dict().items()})
    with (
        open_session(ZenohOptions(listen=[endpoint], namespace=ns)) as a,
        open_session(ZenohOptions(connect=[endpoint], namespace=ns)) as b,
    ):
        pub = a.declare_publisher(keys.learner_weights(ns), reliability=zenoh.Reliability.RELIABLE)
        receiver = WeightReceiver(b, ns)
        time.sleep(0.5)
        for v in range(1, 6):
            pub.put(encode("weights", version=v, updates=10 * v, flat=flat, spec=spec))
        time.sleep(0.5)
        policy = LocalPolicy()
        assert receiver.poll(policy) and policy.version == 5  # older ones were dropped unread
        assert not receiver.poll(policy)
        out = policy(np.zeros(87, np.float32))
        assert out.shape == (2,) and 0 <= out[0] <= 1
        receiver.close()
