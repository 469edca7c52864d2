"""Least privilege on the wire (common/acl.py) and one id, one process
(common/presence.py), on real Zenoh routers and real role processes."""

import json
import signal
import subprocess
import time

import numpy as np
import pytest
import zenoh

from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common import acl, keys
from curiosity_mapper.common.codec import decode, encode
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.signing import generate
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port
from curiosity_mapper.learner.ingest import Ingest
from curiosity_mapper.learner.replay import ReplayBuffer
from tests.monitoring import snapshot
from tests.test_faults import wait_for

CREDENTIALS = "deploy/zenoh/credentials.txt"
NS = "lab1"


def test_the_shipped_router_file_is_the_generators_output():
    text = acl.render(acl.router_config(NS, CREDENTIALS), NS, CREDENTIALS)
    with open("deploy/zenoh/router-auth.json5") as fh:
        assert fh.read() == text


def test_bad_input_is_refused_with_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="bad namespace"):
        acl.role_grants("a b")
    bad = tmp_path / "creds.txt"
    bad.write_text("actor:x\nlearner\n")
    with pytest.raises(ConfigError, match="creds.txt:2: expected user:password"):
        acl.read_credentials(bad)
    bad.write_text("actor:x\n")
    with pytest.raises(ConfigError, match="no login for learner, slam"):
        acl.read_credentials(bad)
    with pytest.raises(ConfigError, match="bad actor id"):
        keys.actor_status(NS, "*")  # a user's '*' is not the ACL's wildcard


def client_config(endpoint, user):
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("connect/endpoints", json.dumps([endpoint]))
    c.insert_json5("listen/endpoints", "[]")
    c.insert_json5(
        "transport/auth/usrpwd", json.dumps({"user": user, "password": f"change-me-{user}"})
    )
    return c


@pytest.fixture(scope="module")
def logins(tmp_path_factory):
    """A router with the generated file and one session per login (two actors)."""
    path = tmp_path_factory.mktemp("acl") / "router.json5"
    path.write_text(acl.render(acl.router_config(NS, CREDENTIALS), NS, CREDENTIALS))
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    conf = zenoh.Config.from_file(str(path))
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    router = zenoh.open(conf)
    sessions = {u: zenoh.open(client_config(endpoint, u)) for u in acl.LOGINS}
    sessions["actor2"] = zenoh.open(client_config(endpoint, "actor"))
    sessions["endpoint"] = endpoint
    time.sleep(0.5)
    yield sessions
    for name, s in sessions.items():
        if name != "endpoint":
            s.close()
    router.close()


def delivered(sessions, publisher, subscriber, key):
    got = []
    sub = sessions[subscriber].declare_subscriber(key, lambda s: got.append(s.payload.to_bytes()))
    publisher = sessions[publisher].declare_publisher(key)  # as the roles publish
    time.sleep(0.3)
    publisher.put(b"forged?")
    deadline = time.monotonic() + 1.0
    while not got and time.monotonic() < deadline:
        time.sleep(0.05)
    sub.undeclare()
    publisher.undeclare()
    return got == [b"forged?"]


def answered(sessions, server, client, key):
    q = sessions[server].declare_queryable(key, lambda query: query.reply(key, b"ack"))
    time.sleep(0.3)
    replies = [r.ok.payload.to_bytes() for r in sessions[client].get(key, timeout=1.0) if r.ok]
    q.undeclare()
    return replies == [b"ack"]


def token_seen(sessions, holder, watcher, role):
    key = keys.alive(NS, role, "x0", "1-h-1")
    token = sessions[holder].liveliness().declare_token(key)
    time.sleep(0.3)
    seen = [r for r in sessions[watcher].liveliness().get(key, timeout=1.0) if r.ok]
    token.undeclare()
    return bool(seen)


W, I = keys.learner_weights(NS), keys.learner_ingest(NS)
RPC, ACT = keys.slam_rpc(NS, "slam0"), keys.serve_act(NS, "policy0")

FORBIDDEN_PUTS = [
    ("actor", "actor2", W),  # an actor host hands the other actors its weights
    ("actor", "serve", W),
    ("slam", "actor", W),
    ("serve", "actor", W),
    ("monitor", "actor", W),
    ("client", "actor", W),
    ("monitor", "learner", keys.learner_status(NS)),  # a monitor puts nothing at all
    ("monitor", "learner", keys.actor_status(NS, "a0")),
    ("actor", "monitor", keys.learner_status(NS)),  # nor may an actor speak for the learner
    ("actor", "monitor", keys.slam_status(NS, "slam0")),
]
FORBIDDEN_SERVES = [
    ("actor", "actor2", I),  # an actor host swallows the others' transitions
    ("actor", "actor2", RPC),
    ("actor", "serve", keys.learner_weights_query(NS)),
    ("serve", "actor", I),
    ("slam", "actor", I),
    ("monitor", "actor", I),
    ("monitor", "actor", RPC),
    ("actor", "client", ACT),
    ("client", "actor", RPC),
]
ALLOWED_PUTS = [
    ("learner", "actor", W),
    ("learner", "serve", W),
    ("learner", "monitor", keys.learner_status(NS)),
    ("actor", "monitor", keys.actor_status(NS, "a0")),
    ("actor", "monitor", keys.actor_episode(NS, "a0")),
    ("slam", "monitor", keys.slam_status(NS, "slam0")),
]
ALLOWED_SERVES = [
    ("learner", "actor", I),
    ("learner", "actor", keys.learner_weights_query(NS)),
    ("learner", "serve", keys.learner_weights_query(NS)),
    ("slam", "actor", RPC),
    ("slam", "monitor", RPC),  # the monitor's map snapshots
    ("serve", "client", ACT),
]


@pytest.mark.integration
@pytest.mark.parametrize("publisher, subscriber, key", FORBIDDEN_PUTS)
def test_a_put_outside_the_role_never_arrives(logins, publisher, subscriber, key):
    assert not delivered(logins, publisher, subscriber, key)


@pytest.mark.integration
@pytest.mark.parametrize("server, client, key", FORBIDDEN_SERVES)
def test_a_queryable_outside_the_role_never_answers(logins, server, client, key):
    assert not answered(logins, server, client, key)


@pytest.mark.integration
@pytest.mark.parametrize("publisher, subscriber, key", ALLOWED_PUTS)
def test_the_roles_own_puts_arrive(logins, publisher, subscriber, key):
    assert delivered(logins, publisher, subscriber, key)


@pytest.mark.integration
@pytest.mark.parametrize("server, client, key", ALLOWED_SERVES)
def test_the_roles_own_queryables_answer(logins, server, client, key):
    assert answered(logins, server, client, key)


@pytest.mark.integration
def test_each_role_declares_only_its_own_liveliness(logins):
    assert token_seen(logins, "actor", "learner", "actor")
    assert token_seen(logins, "slam", "actor", "slam")
    assert not token_seen(logins, "actor", "actor2", "slam")  # no actor poses as a service
    assert not token_seen(logins, "actor", "learner", "learner")
    assert not token_seen(logins, "monitor", "learner", "actor")


def cli(*args, **kw):
    return subprocess.Popen(
        cli_argv(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw
    )


def stop_all(procs):
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=60)
        except subprocess.TimeoutExpired:
            p.kill()


@pytest.mark.integration
@pytest.mark.slow
def test_a_run_through_the_authenticated_router_loses_nothing(tmp_path):
    # ... with the weights signed by the learner and checked by the actors
    private, public = generate(tmp_path / "keys")
    router_file = tmp_path / "router.json5"
    router_file.write_text(acl.render(acl.router_config(NS, CREDENTIALS), NS, CREDENTIALS))
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"

    def login(user):
        path = tmp_path / f"{user}.json5"
        path.write_text(
            json.dumps(
                {
                    "mode": "client",
                    "transport": {
                        "auth": {"usrpwd": {"user": user, "password": f"change-me-{user}"}}
                    },
                }
            )
        )
        return ["--zenoh-config", str(path), "--connect", endpoint, "--namespace", NS]

    procs = [
        cli("router", "--zenoh-config", str(router_file), "--listen", endpoint, "--namespace", NS)
    ]
    try:
        procs.append(
            cli(
                "learner",
                *login("learner"),
                "--out",
                str(tmp_path / "learner"),
                "--ddpg.hidden=32",
                "--replay.min-size=32",
                # backpressure paces the actors to the learner's updates: a
                # known-pose actor can otherwise run its 320 steps before the
                # learner's first update under a loaded CI (it did once)
                "--replay.max-insert-lead=16",
                "--publish-every=2",
                "--no-tensorboard",
                "--status-every=0.5",
                "--sign-key",
                str(private),
            )
        )
        procs.append(cli("slam", *login("slam"), "--rbpf.particles=5"))
        reports = [tmp_path / f"a{i}.json" for i in range(2)]
        actors = [
            cli(
                "actor",
                *login("actor"),
                "--id",
                f"a{i}",
                "--slam",
                "remote" if i == 0 else "truth",
                "--batch-size",
                "16",
                "--max-queued",
                "2",
                "--max-steps",
                "320",
                "--report",
                str(reports[i]),
                "--verify-key",
                str(public),
            )
            for i in range(2)
        ]
        procs += actors
        for a in actors:
            a.wait(timeout=300)
            assert a.returncode == 0, a.stderr.read()[-2000:]
        done = [json.loads(r.read_text()) for r in reports]
        assert [d["env_steps"] for d in done] == [320, 320]
        assert [d["acked_transitions"] for d in done] == [320, 320] and all(
            d["policy_version"] > 0 for d in done
        )
        monitor = ZenohOptions(mode="client", connect=[endpoint], namespace=NS)
        monitor.config_file = login("monitor")[1]
        doc = wait_for(lambda: (d := snapshot(monitor, 1.5))["learner"] and d, 60)
        assert sorted(doc["learner"]["actors_seen"]) == ["a0", "a1"]  # the monitor sees it
        assert {"learner", "slam", "router"} <= set(doc["alive"])
        learner = procs[1]
        learner.send_signal(signal.SIGINT)
        learner.wait(timeout=120)
        summary = json.loads((tmp_path / "learner" / "summary.json").read_text())
        assert summary["per_actor_transitions"] == {"a0": 320, "a1": 320}
        assert (summary["rejected"], summary["gaps"], summary["duplicates"]) == (0, 0, 0)
    finally:
        stop_all(procs)


def batch(actor, incarnation, seq):
    return encode(
        "transitions",
        actor=actor,
        incarnation=incarnation,
        seq=seq,
        policy_version=0,
        obs=np.zeros((2, 4), np.float32),
        action=np.zeros((2, 2), np.float32),
        reward=np.zeros(2, np.float32),
        next_obs=np.zeros((2, 4), np.float32),
        terminated=np.zeros(2, np.float32),
        episode_end=np.zeros(2, np.float32),
    )


def test_the_learner_never_interleaves_two_live_incarnations_of_one_id():
    live = {("a0", "first")}
    ingest = Ingest(ReplayBuffer(100, 4, seed=0), 4, is_live=lambda a, inc: (a, inc) in live)
    assert ingest.handle(batch("a0", "first", 0))[0]
    ok, reply = ingest.handle(batch("a0", "second", 0))
    assert not ok and "held by another live process" in decode(reply)["reason"]
    assert ingest.handle(batch("a0", "first", 1))[0]  # the live one goes on, numbered as before
    ledger = ingest.stats.actors["a0"]
    assert (ledger.received, ledger.gaps, ingest.stats.rejected) == (4, 0, 1)
    live.clear()  # the first process is gone: its successor takes the id over
    assert ingest.handle(batch("a0", "second", 0))[0]
    assert ingest.stats.actors["a0"].incarnation == "second"


def test_liveliness_keys_carry_the_incarnation():
    key = keys.alive("lab/1", "actor", "a0", "17-host.x-42")
    assert keys.parse_alive("lab/1", key) == ("actor", "a0", "17-host.x-42")
    with pytest.raises(ConfigError):
        keys.parse_alive("lab/2", key)


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.parametrize(
    "role, args, flag",
    [
        ("actor", ["--id", "twin", "--slam", "truth", "--weights-timeout", "60"], "--id"),
        ("slam", ["--service-id", "twin"], "--service-id"),
        ("serve", ["--server-id", "twin", "--checkpoint", "results/policies/curiosity_env1.pt",
                   "--http-port", "-1"], "--server-id"),
    ],
)  # fmt: skip
def test_a_second_process_under_a_live_id_refuses_to_start(tmp_path, role, args, flag):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    ns = f"twins{free_tcp_port()}"
    net = ["--connect", endpoint, "--namespace", ns]
    procs = [cli("router", "--listen", endpoint, "--namespace", ns)]
    try:
        first = cli(role, *net, *args)
        procs.append(first)
        probe = ZenohOptions(mode="client", connect=[endpoint], namespace=ns)
        wait_for(lambda: "twin" in snapshot(probe, 1.0)["alive"].get(role, []), 120)
        second = cli(role, *net, *args)
        procs.append(second)
        _, err = second.communicate(timeout=120)
        assert second.returncode != 0
        assert f"{role} id 'twin' is already live in namespace '{ns}'" in err
        assert f"pid {first.pid} on host" in err and flag in err
        assert first.poll() is None  # the live one goes on
    finally:
        stop_all(procs)


@pytest.mark.integration
def test_a_role_the_acl_refuses_says_which_flow_instead_of_hanging(logins, tmp_path):
    answering = logins["learner"].declare_queryable(
        keys.learner_weights_query(NS), lambda q: q.reply(q.key_expr, b"weights")
    )
    wrong = tmp_path / "monitor.json5"  # an actor host given the monitor's login
    wrong.write_text(
        '{mode: "client", transport: {auth: {usrpwd: {user: "monitor", '
        'password: "change-me-monitor"}}}}'
    )
    proc = subprocess.run(
        cli_argv(
            "actor", "--zenoh-config", str(wrong), "--connect", logins["endpoint"],
            "--namespace", NS, "--slam", "truth", "--weights-timeout", "3",
        ),
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    answering.undeclare()
    assert proc.returncode != 0
    assert "access control refuses login 'monitor'" in proc.stderr
    assert f"query on {keys.learner_weights_query(NS)}" in proc.stderr
