"""``curiosity-mapper train --local``: a whole run on one machine.

Starts a Zenoh router on a free loopback port, a SLAM service, the learner and
N actors as separate OS processes (each exactly the command a user would run
on its own machine; the roles join the router as clients). The resolved
configuration is written to ``OUT/config.toml`` first and every role starts
from it (``--config OUT/config.toml``) plus the few flags that are its own
(network, actor id, seed, share of the budget). Each actor gets its
share of the episode (or step) budget and exits when it is done, after its
transitions were acknowledged; the launcher follows the learner's status for
the progress line, then stops the learner (final checkpoint), SLAM and the
router. Ctrl-C or a failing role stops everything in the same order.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import CodecError, decode
from curiosity_mapper.common.config import to_dict
from curiosity_mapper.common.files import atomic_write_text
from curiosity_mapper.common.process import signals_set, stop_processes
from curiosity_mapper.common.runs import run_on_record, set_aside
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session
from curiosity_mapper.run_config import TrainConfig, as_dict, as_toml

CONFIG_FILE = "config.toml"  # the resolved configuration, in the run folder


def prepared(cfg: TrainConfig) -> TrainConfig:
    """``cfg`` as the launcher runs it: the learner writes into the run's
    folder and takes the run's seed and resume (one place says each)."""
    r = cfg.run
    learner = dataclasses.replace(cfg.learner, out=str(r.out), seed=r.seed, resume=r.resume)
    return dataclasses.replace(cfg, learner=learner)


def _share(total: int, parts: int, i: int) -> int:
    """Actor i's quota of ``total`` split over ``parts`` (they add up exactly)."""
    return total // parts + (1 if i < total % parts else 0)


SITTING_STRIDE = 1_000_000  # actor seeds of a run's k-th sitting: seed x 1000 + i + k x this


def sitting(cfg: TrainConfig) -> int:
    """How many launches of this run came before this one: 0 for a new run,
    the lines of ``launches.jsonl`` for a resumed one."""
    path = Path(cfg.run.out) / "launches.jsonl"
    if not cfg.run.resume or not path.is_file():
        return 0
    return sum(1 for line in path.read_text().splitlines() if line.strip())


def actor_instance(cfg: TrainConfig, i: int, k: int = 0) -> dict:
    """What actor i of sitting k has of its own beside the configuration: its
    id, its seed and its share of the run's episode or step budget.

    An actor's seed picks its training flats (``flat:train``), starts and
    exploration noise. A resumed run's actors would otherwise draw the very
    sequence of the first sitting again (a second sitting once replayed 446
    of the first one's 506 flats, in order), so sitting ``k`` of a run
    (:func:`sitting`) gets seeds of its own."""
    r = cfg.run
    budget = {"max_episodes": _share(r.episodes, r.actors, i)} if r.episodes else {}
    budget = budget or {"max_steps": _share(r.steps, r.actors, i)}
    return {"actor_id": f"actor{i}", "seed": r.seed * 1000 + i + SITTING_STRIDE * k, **budget}


_INSTANCE_FLAGS = {
    "actor_id": "--id",
    "seed": "--seed",
    "max_episodes": "--max-episodes",
    "max_steps": "--max-steps",
}


def actor_argv(cfg: TrainConfig, i: int, k: int = 0) -> list[str]:
    """Actor i's own flags (the configuration file and the network aside)."""
    return [
        a for key, v in actor_instance(cfg, i, k).items() for a in (_INSTANCE_FLAGS[key], str(v))
    ]


def role_argvs(
    cfg: TrainConfig, config_file: Path, net: list[str], k: int = 0, logs: Path | None = None
) -> dict[str, list[str]]:
    """Every role's command line (after the console script) for a run whose
    resolved configuration is ``config_file``: the configuration, the
    network (``net``), and what each process has of its own."""
    conf = ["--config", str(config_file)]
    out = {}
    out["slam"] = ["slam", *net, *conf, "--service-id", "slam0", "--threads", str(slam_threads())]
    out["learner"] = ["learner", *net, *conf]
    for i in range(cfg.run.actors):
        report = ["--report", str(logs / f"actor{i}.report.json")] if logs else []
        out[f"actor{i}"] = ["actor", *net, *conf, *report, *actor_argv(cfg, i, k)]
    return out


def check_run(cfg: TrainConfig) -> dict:
    """Everything the roles will be given, checked before any starts: a
    budget, the world loads, the resolved configuration reads back from its
    file, and every role's command line parses into its config. Returns the
    actor configs (as dicts) by actor id."""
    from curiosity_mapper.cli.roles import parse_role
    from curiosity_mapper.common.catalog import resolve_world

    cfg.run.check_budget()
    resolve_world(cfg.actor.env.world)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / CONFIG_FILE
        path.write_text(as_toml(cfg))
        configs = {}
        for name, argv in role_argvs(cfg, path, []).items():
            role_cfg, _ = parse_role(argv[0], argv[1:])
            if name.startswith("actor"):
                configs[name] = to_dict(role_cfg)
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
    def __init__(self, cfg: TrainConfig) -> None:
        # A bad world or flag fails here, before any folder is touched or any
        # role spawned; the learner's networks take the spec the first actor sends.
        cfg = prepared(cfg)
        self.actor_configs = check_run(cfg)
        self.cfg = cfg
        self.run = run = cfg.run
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
        record = {
            "wall_time": time.time(),
            "argv": self.argv,
            "config": as_dict(self.cfg),
            "actor_config": self.actor_config,
        }
        with open(self.out / "launches.jsonl", "a") as fh:
            fh.write(json.dumps(record) + "\n")

    def start(self) -> None:
        r, net = self.run, ["--connect", self.endpoint, "--namespace", self.ns]
        self.actor_config = next(iter(self.actor_configs.values()))
        config_file = self.out / CONFIG_FILE
        atomic_write_text(config_file, as_toml(self.cfg))
        router = {"router": ["router", "--listen", self.endpoint, "--namespace", self.ns]}
        argvs = router | role_argvs(self.cfg, config_file, net, sitting(self.cfg), self.logs)
        for i in range(r.actors):  # an earlier launch's report must not count
            (self.logs / f"actor{i}.report.json").unlink(missing_ok=True)
        for name, argv in argvs.items():
            self._spawn(name, cli_argv(*argv))
            if name == "router" and not r.quiet:
                print(
                    f"[train] router {self.endpoint}, namespace {self.ns}, configuration "
                    f"{self.cfg.name} ({config_file}); watch with: curiosity-mapper monitor "
                    f"--connect {self.endpoint} --namespace {self.ns}",
                    file=sys.stderr,
                    flush=True,
                )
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
            stop_processes([self.procs[n] for n in stage if n in self.procs], timeout)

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


def train_local(cfg: TrainConfig) -> dict:
    launcher = Launcher(cfg)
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
