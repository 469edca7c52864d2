"""Several hosts on one machine: network namespaces joined by veth pairs and a
bridge. The router, the learner + SLAM service and the actors each live in
their own namespace ("host"); links are cut the way a network fails.

Needs root and iproute2 (CI runs as root); skipped otherwise.
"""

import json
import os
import shutil
import subprocess
import time
import uuid

import pytest

from curiosity_mapper.cli.base import cli_argv
from tests.test_faults import first_value, learner_value, wait_for

pytestmark = [
    pytest.mark.integration,
    pytest.mark.slow,
    pytest.mark.skipif(
        os.geteuid() != 0 or shutil.which("ip") is None,
        reason="needs root and iproute2 for network namespaces",
    ),
]

SMALL_LEARNER = [
    "--ddpg.hidden=32",
    "--replay.min-size=50",
    "--publish-every=5",
    "--checkpoint-every=100",
    "--no-tensorboard",
]


def sh(*args):
    subprocess.run(args, check=True, capture_output=True, timeout=30)


class Hosts:
    """Namespaces on a bridge: host name -> (namespace, address)."""

    def __init__(self, names):
        tag = uuid.uuid4().hex[:5]
        self.bridge = f"cmbr{tag}"
        self.subnet = 100 + int(tag, 16) % 150
        self.hosts, self.links = {}, {}
        sh("ip", "link", "add", self.bridge, "type", "bridge")
        sh("ip", "link", "set", self.bridge, "up")
        for i, name in enumerate(names, start=1):
            ns, outer, inner = f"cm{tag}{name}", f"cm{tag}{i}o", f"cm{tag}{i}i"
            addr = f"10.77.{self.subnet}.{i}"
            sh("ip", "netns", "add", ns)
            sh("ip", "link", "add", outer, "type", "veth", "peer", "name", inner)
            sh("ip", "link", "set", inner, "netns", ns)
            sh("ip", "link", "set", outer, "master", self.bridge, "up")
            sh("ip", "netns", "exec", ns, "ip", "addr", "add", f"{addr}/24", "dev", inner)
            sh("ip", "netns", "exec", ns, "ip", "link", "set", inner, "up")
            sh("ip", "netns", "exec", ns, "ip", "link", "set", "lo", "up")
            self.hosts[name], self.links[name] = (ns, addr), outer

    def run(self, host, *args, log):
        ns = self.hosts[host][0]
        return subprocess.Popen(
            ["ip", "netns", "exec", ns, *cli_argv(*args)],
            stdout=log,
            stderr=subprocess.STDOUT,
        )

    def cut(self, host):
        sh("ip", "link", "set", self.links[host], "down")

    def restore(self, host):
        sh("ip", "link", "set", self.links[host], "up")

    def close(self):
        for ns, _ in self.hosts.values():
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        subprocess.run(["ip", "link", "del", self.bridge], capture_output=True)


def kill_all(procs, logs):
    """Whatever still runs after a test (a failed one) is killed; logs closed."""
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait()
    for f in logs:
        f.close()


@pytest.fixture
def hosts():
    h = Hosts(["router", "learner", "actors"])
    yield h
    h.close()


def test_three_hosts_train_and_survive_a_cut_link(hosts, tmp_path):
    router_addr = hosts.hosts["router"][1]
    ep = f"tcp/{router_addr}:7447"
    ns = "netns1"
    net = ["--connect", ep, "--namespace", ns]
    names = ("router", "slam", "learner", "a0", "a1")
    logs = {name: open(tmp_path / f"{name}.log", "wb") for name in names}  # noqa: SIM115
    procs = {}
    try:
        # started in the "wrong" order: actors first, router last; they wait and connect
        for aid in ("a0", "a1"):
            procs[aid] = hosts.run(
                "actors",
                "actor",
                *net,
                "--id",
                aid,
                "--world",
                "env1",
                "--max-steps",
                "700",
                "--batch-size",
                "16",
                "--weights-timeout",
                "180",
                log=logs[aid],
            )
        procs["learner"] = hosts.run(
            "learner",
            "learner",
            *net,
            "--out",
            str(tmp_path / "run"),
            *SMALL_LEARNER,
            log=logs["learner"],
        )
        procs["slam"] = hosts.run(
            "learner",
            "slam",
            *net,
            "--service-id",
            "s0",
            "--rbpf.particles",
            "10",
            log=logs["slam"],
        )
        time.sleep(2)
        procs["router"] = hosts.run(
            "router",
            "router",
            "--listen",
            f"tcp/{router_addr}:7447",
            "--namespace",
            ns,
            log=logs["router"],
        )
        # let them train a while, then cut the actors' host off for 10 s
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and b"episode" not in (tmp_path / "a0.log").read_bytes():
            time.sleep(1)
        hosts.cut("actors")
        time.sleep(10)
        hosts.restore("actors")
        for aid in ("a0", "a1"):
            assert procs[aid].wait(timeout=400) == 0, (tmp_path / f"{aid}.log").read_text()[-3000:]
        procs["learner"].terminate()
        assert procs["learner"].wait(timeout=120) == 0
    finally:
        kill_all(procs.values(), logs.values())
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    # every step of both actors reached the replay exactly once
    assert summary["per_actor_transitions"] == {"a0": 700, "a1": 700}, summary
    assert summary["gaps"] == 0 and summary["rejected"] == 0
    assert min(summary["per_actor_policy_version"].values()) > 0  # weights reached both
    actor_log = (tmp_path / "a0.log").read_text()
    assert "'flushed': True" in actor_log


def monitor(hosts, host, ep, ns):
    """A monitor snapshot taken from inside ``host``."""
    cmd = [
        "ip",
        "netns",
        "exec",
        hosts.hosts[host][0],
        *cli_argv(),
        "monitor",
        "--connect",
        ep,
        "--namespace",
        ns,
        "--once",
        "--json",
        "--wait",
        "2",
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    return json.loads(out.stdout.strip().splitlines()[-1])


def learner_field(hosts, ep, ns, name):
    """A field of the learner's status, from the first snapshot that holds one."""
    return first_value(lambda: learner_value(monitor(hosts, "router", ep, ns), name))


def test_faults_across_hosts(hosts, tmp_path):
    """kill -9 of an actor and its rejoin, the learner stopped and resumed, the
    SLAM service killed and restarted, a 10 s cut: the run goes on each time."""
    router_addr = hosts.hosts["router"][1]
    ep = f"tcp/{router_addr}:7447"
    ns = "netns2"
    net = ["--connect", ep, "--namespace", ns]
    logs = []

    def run(host, name, *args):
        log = open(tmp_path / f"{name}.log", "ab")  # noqa: SIM115
        logs.append(log)
        return hosts.run(host, *args, log=log)

    learner_args = [
        "learner",
        *net,
        "--out",
        str(tmp_path / "run"),
        *SMALL_LEARNER,
        "--status-every=0.5",
    ]
    procs = {
        "router": run("router", "router", "router", "--listen", ep, "--namespace", ns),
        "learner": run("learner", "learner", *learner_args),
        "slam": run(
            "learner", "slam", "slam", *net, "--service-id", "s0", "--rbpf.particles", "10"
        ),
    }
    for aid in ("a0", "a1"):
        procs[aid] = run(
            "actors",
            aid,
            "actor",
            *net,
            "--id",
            aid,
            "--world",
            "env1",
            "--batch-size",
            "16",
            "--status-every",
            "0.5",
        )
    try:

        def steps(doc, aid):
            return (doc["actors"].get(aid) or {}).get("steps") or 0

        wait_for(
            lambda: (
                (d := monitor(hosts, "router", ep, ns))
                and steps(d, "a0") > 50
                and steps(d, "a1") > 50
                and d["learner"]
                and d
            )
        )
        # 1. kill -9 an actor, start it again under the same id
        procs["a1"].kill()
        procs["a1"].wait()
        procs["a1"] = run(
            "actors",
            "a1b",
            "actor",
            *net,
            "--id",
            "a1",
            "--world",
            "env1",
            "--batch-size",
            "16",
            "--status-every",
            "0.5",
            "--seed",
            "9",
        )
        wait_for(
            lambda: (
                (d := monitor(hosts, "router", ep, ns))["actors"].get("a1", {}).get("state") == "ok"
                and steps(d, "a1") > 20
            )
        )
        # 2. the learner stopped (SIGTERM: checkpoint) and resumed
        before = learner_field(hosts, ep, ns, "policy_version")
        procs["learner"].terminate()
        assert procs["learner"].wait(timeout=120) == 0
        procs["learner"] = run("learner", "learner2", *learner_args, "--resume")
        lr = wait_for(
            lambda: (
                learner_value(d := monitor(hosts, "router", ep, ns), "state") == "ok"
                and learner_value(d, "policy_version", -1) > before
                and d["learner"]
            )
        )
        assert lr["gaps"] == 0
        # 3. the SLAM service killed and restarted: actors reopen sessions and go on
        procs["slam"].kill()
        procs["slam"].wait()
        procs["slam"] = run(
            "learner", "slam2", "slam", *net, "--service-id", "s0", "--rbpf.particles", "10"
        )
        marks = {a: steps(monitor(hosts, "router", ep, ns), a) for a in ("a0", "a1")}
        wait_for(
            lambda: (
                all(
                    steps(d := monitor(hosts, "router", ep, ns), a) > marks[a] + 30
                    for a in ("a0", "a1")
                )
                # a service seen alive before its first status reports sessions None
                and ((d["slam"].get("s0") or {}).get("sessions") or 0) >= 2
            )
        )
        # 4. the actors' link cut for 10 s; afterwards the learner goes on updating
        updates = learner_field(hosts, ep, ns, "updates")
        hosts.cut("actors")
        time.sleep(10)
        hosts.restore("actors")
        wait_for(
            lambda: learner_value(monitor(hosts, "router", ep, ns), "updates", 0) > updates + 50
        )
        for aid in ("a0", "a1"):
            assert procs[aid].poll() is None, (tmp_path / f"{aid}.log").read_text()[-2000:]
        procs["a0"].terminate()
        procs["a1"].terminate()
        assert procs["a0"].wait(timeout=120) == 0 and procs["a1"].wait(timeout=120) == 0
        procs["learner"].terminate()
        assert procs["learner"].wait(timeout=120) == 0
    finally:
        kill_all(procs.values(), logs)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["gaps"] == 0 and summary["rejected"] == 0
    assert "'flushed': True" in (tmp_path / "a0.log").read_text()
    assert "SLAM session lost" in (tmp_path / "a0.log").read_text()
