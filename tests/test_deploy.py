"""The deployment configs in deploy/ do what they say, on real Zenoh sessions."""

import json
import subprocess
import time
from pathlib import Path

import pytest
import zenoh

from curiosity_mapper.common.transport import free_tcp_port

DEPLOY = Path("deploy/zenoh")


def config(path=None, mode="client", endpoint="", user=None, password=None, tls=None):
    c = zenoh.Config.from_file(str(path)) if path else zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    if mode == "router":
        c.insert_json5("listen/endpoints", json.dumps([endpoint]))
    else:
        c.insert_json5("connect/endpoints", json.dumps([endpoint]))
        c.insert_json5("listen/endpoints", "[]")
    if user:
        c.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password}))
    for key, value in (tls or {}).items():
        c.insert_json5(f"transport/link/tls/{key}", json.dumps(str(value)))
    return c


@pytest.mark.parametrize("name", sorted(p.name for p in DEPLOY.glob("*.json5")))
def test_every_config_loads(name):
    zenoh.Config.from_file(str(DEPLOY / name))


@pytest.mark.integration
def test_acl_keeps_intruders_watchers_and_other_runs_out():
    # (each role's own rules: tests/test_acl.py)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    got = []
    with zenoh.open(config(DEPLOY / "router-auth.json5", "router", endpoint)):
        learner = zenoh.open(
            config(endpoint=endpoint, user="learner", password="change-me-learner")
        )
        actor = zenoh.open(config(endpoint=endpoint, user="actor", password="change-me-actor"))
        monitor = zenoh.open(
            config(endpoint=endpoint, user="monitor", password="change-me-monitor")
        )
        watcher = zenoh.open(  # another session: a put reaches its own session's subscribers
            config(endpoint=endpoint, user="monitor", password="change-me-monitor")
        )
        sub = watcher.declare_subscriber(
            "lab1/actor/*/status", lambda s: got.append(s.payload.to_bytes())
        )
        time.sleep(0.5)
        with pytest.raises(zenoh.ZError):  # no credentials: the router refuses the session
            zenoh.open(config(endpoint=endpoint))
        with pytest.raises(zenoh.ZError):  # wrong password
            zenoh.open(config(endpoint=endpoint, user="actor", password="guess"))
        monitor.put("lab1/actor/a0/status", b"monitor")  # watchers may not publish
        learner.put("lab1/actor/a0/status", b"learner")  # nor speak for an actor
        actor.put("lab2/actor/a0/status", b"other run")  # nor may anyone outside lab1
        actor.put("lab1/actor/a0/status", b"actor")
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        assert got == [b"actor"]
        sub.undeclare()
        for s in (learner, actor, monitor, watcher):
            s.close()


@pytest.mark.integration
def test_tls_link_with_the_generated_ca(tmp_path):
    certs = tmp_path / "certs"
    subprocess.run(
        ["bash", "deploy/make-certs.sh", "localhost", str(certs)],
        check=True,
        capture_output=True,
        timeout=60,
    )
    endpoint = f"tls/localhost:{free_tcp_port()}"
    tls = {
        "listen_private_key": certs / "router.key",
        "listen_certificate": certs / "router.crt",
        "root_ca_certificate": certs / "ca.crt",
    }
    got = []
    with zenoh.open(config(DEPLOY / "router-tls.json5", "router", endpoint, tls=tls)):
        client_tls = {"root_ca_certificate": certs / "ca.crt"}
        a = zenoh.open(config(DEPLOY / "client-tls.json5", endpoint=endpoint, tls=client_tls))
        b = zenoh.open(config(DEPLOY / "client-tls.json5", endpoint=endpoint, tls=client_tls))
        sub = a.declare_subscriber("lab1/x", lambda s: got.append(s.payload.to_bytes()))
        time.sleep(0.5)
        b.put("lab1/x", b"over tls")
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            time.sleep(0.05)
        assert got == [b"over tls"]
        sub.undeclare()
        a.close()
        b.close()
