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
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import CodecError, decode
from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.process import signals_set
from curiosity_mapper.common.runs import run_on_record, set_aside
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session

REWARDS = ["curiosity", "sparse", "oracle", "infogain"]


@dataclass
class LocalRun:
    """A training run on this machine (``train --local`` / ``--serial``)."""

    actors: int = param(2, "actor processes")
    reward: str = param("curiosity", "reward function", choices=REWARDS)
    start: str = param("fixed", "fixed (start 0) or random starts", choices=["fixed", "random"])
    world: str = param("env1", "training world (env1|env2|env3, procedural[:SEED], a YAML)")
    episodes: int = param(0, "stop after N episodes in all (give this or --steps)")
    steps: int = param(0, "stop after N env steps in all (give this or --episodes)")
    out: Path = param(Path("runs/train"), "run folder: checkpoints, curves, logs")
    namespace: str = param("", "key prefix (empty: local<port>)")
    port: int = param(0, "the router's loopback port (0: a free one)")
    resume: bool = param(False, "the learner continues the run in --out")
    seed: int = param(
        0,
        "seed of the learner and (x1000 + i) of actor i; a resumed run's k-th sitting adds "
        "k x 1e6 to the actors' seeds, so it draws new flats, starts and noise",
    )
    learner_arg: list[str] = param(
        [],
        "extra flag for the learner, e.g. --learner-arg=--ddpg.n-step=5",
        metavar="FLAG",
    )
    actor_arg: list[str] = param(
        [],
        "extra flag for every actor, e.g. --actor-arg=--novelty-sectors=8",
        metavar="FLAG",
    )
    slam_arg: list[str] = param(
        [], "extra flag for the SLAM service, e.g. --slam-arg=--rbpf.particles=30", metavar="FLAG"
    )
    quiet: bool = param(False, "no progress line")

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        if self.actors < 1:
            raise ConfigError("--actors must be >= 1")
        if (self.episodes > 0) == (self.steps > 0) or min(self.episodes, self.steps) < 0:
            raise ConfigError("give exactly one of --episodes N or --steps N (N >= 1)")


def actor_quota(run: LocalRun, i: int) -> list[str]:
    """Actor i's share of the run's episode or step budget, as its flags."""
    if run.episodes:
        return ["--max-episodes", str(_share(run.episodes, run.actors, i))]
    return ["--max-steps", str(_share(run.steps, run.actors, i))]


SITTING_STRIDE = 1_000_000  # actor seeds of a run's k-th sitting: seed x 1000 + i + k x this


def sitting(run: LocalRun) -> int:
    """How many launches of this run came before this one: 0 for a new run,
    the lines of ``launches.jsonl`` for a resumed one."""
    path = Path(run.out) / "launches.jsonl"
    if not run.resume or not path.is_file():
        return 0
    return sum(1 for line in path.read_text().splitlines() if line.strip())


def actor_argv(run: LocalRun, i: int, k: int = 0) -> list[str]:
    """Actor i's own flags (the network's aside), the same for every launcher.

    An actor's seed picks its training flats (``flat:train``), starts and
    exploration noise. A resumed run's actors would otherwise draw the very
    sequence of the first sitting again (issue 17's run 9: its second sitting
    replayed 446 of the first sitting's 506 flats, in order), so sitting ``k``
    of a run (:func:`sitting`) gets seeds of its own."""
    return [
        "--id",
        f"actor{i}",
        "--seed",
        str(run.seed * 1000 + i + SITTING_STRIDE * k),
        "--world",
        run.world,
        "--start",
        run.start,
        "--reward",
        run.reward,
        *actor_quota(run, i),
        *run.actor_arg,
    ]


def check_run(run: LocalRun) -> dict:
    """Everything the roles will be given, checked before any starts: the
    world loads, and every role's flags parse into its config. Returns the
    actor configs (as dicts) by actor id."""
    from curiosity_mapper.cli.roles import parse_role
    from curiosity_mapper.common.catalog import resolve_world
    from curiosity_mapper.common.config import to_dict

    resolve_world(run.world)
    parse_role("learner", ["--out", str(run.out), *run.learner_arg])
    parse_role("slam", list(run.slam_arg))
    configs = {}
    for i in range(run.actors):
        cfg, _ = parse_role("actor", actor_argv(run, i))
        if cfg.env.world != run.world:
            resolve_world(cfg.env.world)  # an --actor-arg=--world=... of its own
        configs[f"actor{i}"] = to_dict(cfg)
    return configs


def actor_reports(folder: Path, ids: list[str]) -> dict[str, dict]:
    """The final reports the actors wrote (``--report``), by id; missing ones
    (an actor that died) are left out."""
    out = {}
    for ident in ids:
        path = folder / f"{ident}.report.json"
        if path.is_file():
            out[ident] = json.loads(path.read_text())
    return out


def summarize(learner: dict, reports: dict[str, dict], actor_ids: list[str]) -> dict:
    """The run's summary in the contract's keys: ``env_steps`` as the actors
    counted them, ``transitions_received`` as the learner did."""
    keys_ = [
        "episodes",
        "transitions_received",
        "per_actor_transitions",
        "learner_updates",
        "policy_version",
        "checkpoint",
    ]
    out = {k: learner.get(k) for k in keys_}
    counted = [reports[a]["env_steps"] for a in actor_ids if a in reports]
    out["env_steps"] = int(sum(counted)) if len(counted) == len(actor_ids) else None
    out["per_actor_env_steps"] = {a: reports[a]["env_steps"] for a in actor_ids if a in reports}
    out["actors_reported"] = len(counted)
    out["actor_episodes"] = int(sum(reports[a]["episodes"] for a in reports))
    for k in (
        "rejected",
        "gaps",
        "duplicates",
        "per_actor_policy_version",
        "max_policy_lag",
        "guided_episodes",
        "observation_spec",
    ):
        out[k] = learner.get(k)
    return out


class Launcher:
    def __init__(self, run: LocalRun) -> None:
        # A bad world or flag fails here, before any folder is touched or any
        # role spawned; the learner's networks take the spec the first actor sends.
        self.actor_configs = check_run(run)
        self.run = run
        self.port = run.port or free_tcp_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.ns = run.namespace or f"local{self.port}"
        self.out = Path(run.out)
        if not run.resume and run_on_record(self.out):
            stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
            moved = set_aside(self.out, stamp)
            print(
                f"[train] {self.out} held an earlier run: moved to {moved} "
                "(--resume goes on with a run instead)",
                file=sys.stderr,
                flush=True,
            )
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
        self.argv[name] = argv[len(cli_argv()) :]

    def _record(self) -> None:
        """Append this launch to ``DIR/launches.jsonl``: every role's flags and
        the actor config they resolve to, so a run says how it was trained (a
        resumed run adds a line)."""
        record = {"wall_time": time.time(), "argv": self.argv, "actor_config": self.actor_config}
        with open(self.out / "launches.jsonl", "a") as fh:
            fh.write(json.dumps(record) + "\n")

    def start(self) -> None:
        r, net = self.run, ["--connect", self.endpoint, "--namespace", self.ns]
        self.actor_config = next(iter(self.actor_configs.values()))
        self._spawn("router", cli_argv("router", "--listen", self.endpoint, "--namespace", self.ns))
        if not r.quiet:
            print(
                f"[train] router {self.endpoint}, namespace {self.ns}; watch with: "
                f"curiosity-mapper monitor --connect {self.endpoint} --namespace {self.ns}",
                file=sys.stderr,
                flush=True,
            )
        slam = cli_argv("slam", *net, "--service-id", "slam0", "--threads", str(slam_threads()))
        self._spawn("slam", [*slam, *r.slam_arg])
        learner = cli_argv(
            "learner", *net, "--out", str(self.out), "--seed", str(r.seed), *r.learner_arg
        )
        if r.resume:
            learner.append("--resume")
        self._spawn("learner", learner)
        k = sitting(r)
        for i in range(r.actors):
            path = self.logs / f"actor{i}.report.json"
            path.unlink(missing_ok=True)  # an earlier launch's report must not count
            report = ["--report", str(path)]
            self._spawn(f"actor{i}", cli_argv("actor", *net, *report, *actor_argv(r, i, k)))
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
        line = (
            f"[train] {now - t0:6.0f} s  episodes {st.get('episodes', 0):4d}"
            f"  transitions {sum(eps):7d}  updates {st.get('updates', 0):7d}"
            f"  policy v{st.get('policy_version', 0)}"
        )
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
        actors = [n for n in self.procs if n.startswith("actor")]
        out = summarize(data, actor_reports(self.logs, actors), actors)
        out["pids"] = {
            "learner": self.procs["learner"].pid,
            "slam": self.procs["slam"].pid,
            "actors": [self.procs[n].pid for n in actors],
            "router": self.procs["router"].pid,
        }
        out["exit_codes"] = {n: p.returncode for n, p in self.procs.items()}
        out["out"] = str(self.out)
        out["curves"] = str(self.out / "curves.png")
        return out


def slam_threads() -> int:
    """The SLAM service's share of this machine's cores in a local run: the
    learner keeps one, the filter half of the rest, at least one. Measured
    on two cores (bench train, 2 actors, RBPF): the filter on both threads
    took 51 ms CPU per env step and the run made 19.8 env steps/s; on one,
    37.5 ms and 24.3/s (its parallel kernels only contended with the learner)."""
    return max(1, (len(os.sched_getaffinity(0)) - 1) // 2)


def _share(total: int, parts: int, i: int) -> int:
    """Actor i's quota of ``total`` split over ``parts`` (they add up exactly)."""
    return total // parts + (1 if i < total % parts else 0)


def train_local(run: LocalRun) -> dict:
    launcher = Launcher(run)
    with signals_set(launcher.stop):
        try:
            launcher.start()
            reason = launcher.wait()
            print(f"[train] stopping: {reason}", file=sys.stderr)
        finally:
            launcher.shutdown()
    result = launcher.summary()
    result["stop_reason"] = reason
    return result
