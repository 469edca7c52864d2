"""``curiosity-mapper train --local``: a whole run on one machine.

Starts a Zenoh router on a free loopback port, a SLAM service, the learner and
N actors as separate OS processes (each exactly the command a user would run
on its own machine; the roles join the router as clients). Each actor gets its
share of the episode (or step) budget and exits when it is done, after its
transitions were acknowledged; the launcher follows the learner's status for
the progress line, then stops the learner (final checkpoint), SLAM and the
router. Ctrl-C or a failing role stops everything in the same order.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from common import keys
from common.codec import CodecError, decode
from common.runs import run_on_record, set_aside
from common.transport import ZenohOptions, free_tcp_port, open_session


@dataclass
class LocalRun:
    actors: int = 2
    reward: str = "curiosity"
    start: str = "fixed"
    world: str = "env1"
    episodes: int = 0
    steps: int = 0
    out: Path = Path("runs/train")
    namespace: str = ""
    resume: bool = False
    seed: int = 0
    learner_args: list[str] = field(default_factory=list)
    actor_args: list[str] = field(default_factory=list)
    slam_args: list[str] = field(default_factory=list)
    quiet: bool = False
    port: int = 0  # the router's loopback port; 0: a free one


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "common.cli", *args]


class Launcher:
    def __init__(self, run: LocalRun) -> None:
        if run.actors < 1:
            raise ValueError("--actors must be >= 1")
        if run.episodes <= 0 and run.steps <= 0:
            raise ValueError("give --episodes N or --steps N")
        self.run = run
        self.port = run.port or free_tcp_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.ns = run.namespace or f"local{self.port}"
        self.out = Path(run.out)
        if not run.resume and run_on_record(self.out):
            stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
            moved = set_aside(self.out, stamp)
            print(f"[train] {self.out} held an earlier run: moved to {moved} "
                  "(--resume goes on with a run instead)", file=sys.stderr, flush=True)  # fmt: skip
        self.logs = self.out / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, subprocess.Popen] = {}
        self.argv: dict[str, list[str]] = {}
        self.actor_config: dict = {}
        self.status: dict = {}
        self.stop = threading.Event()
        self._last_line = 0.0

    def _spawn(self, name: str, argv: list[str]) -> None:
        log = open(self.logs / f"{name}.log", "ab")  # noqa: SIM115 (owned by the child)
        self.procs[name] = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT)
        self.argv[name] = argv[3:]  # without "python -m common.cli"

    def _record(self) -> None:
        """Append this launch to ``DIR/launches.jsonl``: every role's flags and
        the actor config they resolve to, so a run says how it was trained (a
        resumed run adds a line)."""
        record = {"wall_time": time.time(), "argv": self.argv, "actor_config": self.actor_config}
        with open(self.out / "launches.jsonl", "a") as fh:
            fh.write(json.dumps(record) + "\n")

    def start(self) -> None:
        r, net = self.run, ["--connect", self.endpoint, "--namespace", self.ns]
        # Bad --actor-arg flags fail here, before any spawn; the learner's
        # networks take the observation the actors' env gives.
        self.actor_config = resolved_actor_config(r.actor_args)
        sectors = self.actor_config["env"]["novelty_sectors"]
        self._spawn("router", _cli("router", "--listen", self.endpoint, "--namespace", self.ns))
        if not r.quiet:
            print(f"[train] router {self.endpoint}, namespace {self.ns}; watch with: "
                  f"curiosity-mapper monitor --connect {self.endpoint} --namespace {self.ns}",
                  file=sys.stderr, flush=True)  # fmt: skip
        self._spawn("slam", _cli("slam", *net, "--service-id", "slam0", *r.slam_args))
        learner = _cli("learner", *net, "--out", str(self.out), "--seed", str(r.seed),
                       "--novelty-sectors", str(sectors), *r.learner_args)  # fmt: skip
        if r.resume:
            learner.append("--resume")
        self._spawn("learner", learner)
        for i in range(r.actors):
            quota = ["--max-episodes", str(_share(r.episodes, r.actors, i))] if r.episodes else [
                "--max-steps", str(_share(r.steps, r.actors, i))]  # fmt: skip
            self._spawn(f"actor{i}", _cli(
                "actor", *net, "--id", f"actor{i}", "--seed", str(r.seed * 1000 + i),
                "--world", r.world, "--start", r.start, "--reward", r.reward, *quota,
                *r.actor_args,
            ))  # fmt: skip
        self._record()

    def _progress(self, st: dict, t0: float) -> None:
        """One status line: redrawn in a terminal, every 10 s in a log."""
        if self.run.quiet:
            return
        now = time.monotonic()
        tty = sys.stderr.isatty()
        if now - self._last_line < (1.0 if tty else 10.0):
            return
        self._last_line = now
        eps = [a.get("received", 0) for a in st.get("actors", {}).values()]
        line = (f"[train] {now - t0:6.0f} s  episodes {st.get('episodes', 0):4d}"
                f"  transitions {sum(eps):7d}  updates {st.get('updates', 0):7d}"
                f"  policy v{st.get('policy_version', 0)}")  # fmt: skip
        print(("\r" + line) if tty else line, end="" if tty else "\n", file=sys.stderr, flush=True)

    def _dead(self) -> str | None:
        for name, p in self.procs.items():
            code = p.poll()
            if code is not None and (code != 0 or not name.startswith("actor")):
                return f"{name} exited with status {code} (see {self.logs / name}.log)"
        return None

    def _actors_done(self) -> bool:
        return all(p.poll() == 0 for n, p in self.procs.items() if n.startswith("actor"))

    def wait(self) -> str:
        """Follow the learner until the goal, a dead role or a stop request."""
        r, t0 = self.run, time.monotonic()
        with open_session(ZenohOptions(connect=[self.endpoint], namespace=self.ns)) as session:

            def on_status(sample) -> None:
                try:
                    msg = decode(sample.payload, expect="status")
                    self.status = msg["stats"]
                except CodecError:
                    pass

            sub = session.declare_subscriber(keys.learner_status(self.ns), on_status)
            reason = "stopped"
            while not self.stop.is_set():
                time.sleep(0.5)
                st = self.status
                self._progress(st, t0)
                dead = self._dead()
                if dead:
                    reason = dead
                    break
                if self._actors_done():
                    reason = "every actor finished its share"
                    break
            sub.undeclare()
        if not r.quiet and sys.stderr.isatty():
            print(file=sys.stderr)
        return reason

    def shutdown(self, timeout: float = 60.0) -> None:
        """Stop the actors together (they flush to the learner), then the
        learner (it checkpoints), the SLAM service and the router; a role that
        outlives ``timeout`` is killed."""
        actors = [n for n in self.procs if n.startswith("actor")]
        for stage in (actors, ["learner"], ["slam"], ["router"]):
            live = [self.procs[n] for n in stage if n in self.procs]
            live = [p for p in live if p.poll() is None]
            for p in live:
                p.send_signal(signal.SIGTERM)
            deadline = time.monotonic() + timeout
            for p in live:
                try:
                    p.wait(timeout=max(deadline - time.monotonic(), 0.1))
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()

    def summary(self) -> dict:
        path = self.out / "summary.json"
        data = json.loads(path.read_text()) if path.is_file() else {}
        keys_ = ["episodes", "env_steps", "transitions_received", "per_actor_transitions",
                 "learner_updates", "policy_version", "checkpoint"]  # fmt: skip
        out = {k: data.get(k) for k in keys_}
        out["pids"] = {
            "learner": self.procs["learner"].pid,
            "slam": self.procs["slam"].pid,
            "actors": [p.pid for n, p in self.procs.items() if n.startswith("actor")],
            "router": self.procs["router"].pid,
        }
        out["exit_codes"] = {n: p.returncode for n, p in self.procs.items()}
        out["out"] = str(self.out)
        out["curves"] = str(self.out / "curves.png")
        for k in (
            "rejected",
            "gaps",
            "duplicates",
            "per_actor_policy_version",
            "max_policy_lag",
            "guided_episodes",
        ):
            out[k] = data.get(k)
        return out


def resolved_actor_config(actor_args: list[str]) -> dict:
    """The ActorConfig (as a dict) that ``actor`` builds from these extra flags."""
    from actors.actor import ActorConfig
    from common.cli import build_parser
    from common.config import from_namespace, to_dict

    args = build_parser().parse_args(["actor", *actor_args])
    return to_dict(from_namespace(ActorConfig, args, flatten=("env",)))


def _share(total: int, parts: int, i: int) -> int:
    """Actor i's quota of ``total`` split over ``parts`` (they add up exactly)."""
    return total // parts + (1 if i < total % parts else 0)


def train_local(run: LocalRun) -> dict:
    launcher = Launcher(run)
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, lambda *_: launcher.stop.set())
    signal.signal(signal.SIGTERM, lambda *_: launcher.stop.set())
    try:
        launcher.start()
        reason = launcher.wait()
        print(f"[train] stopping: {reason}", file=sys.stderr)
    finally:
        launcher.shutdown()
        signal.signal(signal.SIGINT, previous)
    result = launcher.summary()
    result["stop_reason"] = reason
    return result
