"""``curiosity-mapper monitor``: watch a run from anywhere on its Zenoh network.

Read-only by construction: it subscribes to the telemetry keys of
:func:`common.keys.telemetry_keys` (status and episode messages, which their
publishers send with congestion control DROP, so a slow monitor loses
telemetry, never slows training) and to the liveliness tokens of every role.
Zenoh callbacks only put samples into a bounded queue (dropped and counted
when full); decoding and drawing happen on the main thread.

:class:`RunView` turns messages into the dashboard's state and the
``--once --json`` document; it knows nothing of Zenoh, so tests feed it
directly.
"""

from __future__ import annotations

import contextlib
import json
import queue
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import CodecError, decode, encode
from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError, RunFailed

TELEMETRY_ROLES = ("actor", "learner", "slam")  # roles that publish status messages


CONNECT_FLOOR_S = 5.0  # the least --once / --map waits for the endpoint to answer


@dataclass
class MonitorConfig:
    """What the monitor listens for and how long."""

    silent_after: float = param(6.0, "flag a role silent after this long without telemetry, s")
    wait: float = param(
        5.0,
        "--once / --map: seconds to listen before answering (and, 5 at least, to reach --connect)",
    )
    refresh: float = param(1.0, "dashboard refresh period, s")
    queue_size: int = param(10_000, "samples held between Zenoh and the main thread")


class RunView:
    """What can be seen of one run: liveliness plus the newest telemetry."""

    def __init__(self, namespace: str, silent_after: float = 6.0, clock=time.monotonic) -> None:
        self.ns, self.silent_after, self.clock = namespace, silent_after, clock
        self.alive: dict[tuple[str, str], bool] = {}
        self.status: dict[tuple[str, str], tuple[float, dict]] = {}
        self.episodes: dict[str, dict] = {}  # actor id -> newest episode message
        self.episodes_seen: dict[str, int] = {}
        self._tokens: dict[tuple[str, str], set[str]] = {}
        self.undecodable = 0
        self.last_error = ""

    # -- input ------------------------------------------------------------------

    def on_alive(self, key: str, present: bool) -> None:
        """A token came or went: an id is alive while any process holds it
        (a restarted one's token may come before the old one's goes)."""
        try:
            role, ident, incarnation = keys.parse_alive(self.ns, key)
        except ConfigError as exc:  # a token of an older version, or not ours
            self.undecodable += 1
            self.last_error = str(exc)
            return
        held = self._tokens.setdefault((role, ident), set())
        (held.add if present else held.discard)(incarnation)
        self.alive[(role, ident)] = bool(held)

    def on_sample(self, key: str, payload: bytes) -> None:
        try:
            msg = decode(payload, expect=("status", "episode"))
        except CodecError as exc:
            self.undecodable += 1
            self.last_error = f"{key}: {exc}"
            return
        if msg.kind == "episode":
            actor = msg["actor"]
            self.episodes[actor] = dict(msg.fields)
            self.episodes_seen[actor] = self.episodes_seen.get(actor, 0) + 1
        elif msg["role"] in TELEMETRY_ROLES:
            self.status[(msg["role"], msg["id"])] = (self.clock(), dict(msg["stats"]))

    # -- output -----------------------------------------------------------------

    def _state(self, role: str, ident: str) -> tuple[str, float | None]:
        """('ok' | 'waiting' | 'silent' | 'gone', seconds since its last
        status); 'waiting': an actor's status says it waits for its first weights."""
        seen = self.status.get((role, ident))
        age = None if seen is None else self.clock() - seen[0]
        if self.alive.get((role, ident)) is False:
            return "gone", age
        if age is None or age > self.silent_after:
            return "silent", age
        if seen[1].get("phase") == "waiting":
            return "waiting", age
        return "ok", age

    def _ids(self, role: str) -> list[str]:
        seen = set(self.alive) | set(self.status)
        return sorted(i for r, i in seen if r == role)

    def _base(self, role: str, ident: str) -> dict:
        state, age = self._state(role, ident)
        return {
            "state": state,
            "alive": bool(self.alive.get((role, ident), False)),
            "age_s": None if age is None else round(age, 1),
        }

    def actor(self, ident: str) -> dict:
        st = self.status.get(("actor", ident), (0.0, {}))[1]
        last = self.episodes.get(ident) or st.get("last_episode") or {}
        return {
            **self._base("actor", ident),
            **{
                k: st.get(k)
                for k in (
                    "steps",
                    "steps_per_s",
                    "episodes",
                    "policy_version",
                    "policy_lag",
                    "unacked_batches",
                    "resends",
                    "blocked_s",
                    "weights_rejected",
                )
            },
            "last_episode": {
                k: last.get(k)
                for k in ("episode", "completeness", "actions", "length_m", "return", "crashed")
            },
            "slam": st.get("slam", {}),
            "noise": st.get("noise", {}),
        }

    def learner(self) -> dict | None:
        ids = self._ids("learner")
        if not ids:
            return None
        st = self.status.get(("learner", ids[0]), (0.0, {}))[1]
        cap = st.get("replay_capacity") or 0
        per_actor = st.get("actors") or {}
        return {
            **self._base("learner", ids[0]),
            **{
                k: st.get(k)
                for k in (
                    "updates",
                    "updates_per_s",
                    "policy_version",
                    "replay_size",
                    "replay_capacity",
                    "samples_per_insert",
                    "episodes",
                    "rejected",
                    "last_rejection",
                    "losses",
                    "device",
                )
            },
            "replay_fill": round(st["replay_size"] / cap, 4) if cap else None,
            "gaps": sum(int(a.get("gaps", 0)) for a in per_actor.values()),
            "actors_seen": sorted(per_actor),
        }

    def slam(self, ident: str) -> dict:
        st = self.status.get(("slam", ident), (0.0, {}))[1]
        return {
            **self._base("slam", ident),
            **{
                k: st.get(k)
                for k in (
                    "sessions",
                    "updates_per_s",
                    "requests_per_s",
                    "latency_ms_p50",
                    "latency_ms_p99",
                    "served",
                    "rejected",
                    "expired",
                    "queue_dropped",
                )
            },
        }

    def snapshot(self) -> dict:
        """The ``--once --json`` document."""
        alive: dict[str, list[str]] = {}
        for (role, ident), present in sorted(self.alive.items()):
            if present:
                alive.setdefault(role, []).append(ident)
        return {
            "namespace": self.ns,
            "alive": alive,
            "actors": {i: self.actor(i) for i in self._ids("actor")},
            "learner": self.learner(),
            "slam": {i: self.slam(i) for i in self._ids("slam")},
            "telemetry_undecodable": self.undecodable,
        }


# -- transport -----------------------------------------------------------------


class _Feed:
    """Zenoh callbacks -> a bounded queue -> the view, on the caller's thread."""

    def __init__(self, session, view: RunView, key_exprs: list[str], size: int) -> None:
        import zenoh

        self.view = view
        self.q: queue.Queue = queue.Queue(maxsize=size)
        self.dropped = 0

        def put(item) -> None:
            try:
                self.q.put_nowait(item)
            except queue.Full:
                self.dropped += 1

        def on_sample(sample) -> None:
            put(("sample", str(sample.key_expr), sample.payload.to_bytes()))

        def on_alive(sample) -> None:
            put(("alive", str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT))

        self.subs = [session.declare_subscriber(k, on_sample) for k in key_exprs]
        self.subs.append(
            session.liveliness().declare_subscriber(
                keys.alive_pattern(view.ns), on_alive, history=True
            )
        )

    def drain(self, timeout: float = 0.0) -> None:
        deadline = time.monotonic() + timeout
        while True:
            try:
                what, key, value = self.q.get(timeout=max(deadline - time.monotonic(), 0.0))
            except queue.Empty:
                return
            if what == "alive":
                self.view.on_alive(key, value)
            else:
                self.view.on_sample(key, value)

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()


def _answering_session(zopts, wait: float):
    """A session for a command that answers once: an endpoint that is not up
    within ``wait`` seconds (at least :data:`CONNECT_FLOOR_S`, so that a short
    listening window on a busy host still reaches a live router) is an
    error, not a wait without end."""
    import zenoh

    from curiosity_mapper.common.transport import open_session, zenoh_reason

    patience = max(wait, CONNECT_FLOOR_S)
    try:
        return open_session(zopts, connect_timeout=patience)
    except zenoh.ZError as exc:
        raise RunFailed(
            f"could not reach {', '.join(zopts.connect)} in {patience:.0f} s (or open its "
            f"session): {zenoh_reason(exc)}"
        ) from None


def watch_once(zopts, cfg: MonitorConfig) -> dict:
    """Listen for ``cfg.wait`` seconds; the snapshot then."""

    view = RunView(zopts.namespace, cfg.silent_after)
    with _answering_session(zopts, cfg.wait) as session:
        feed = _Feed(session, view, keys.telemetry_keys(zopts.namespace), cfg.queue_size)
        deadline = time.monotonic() + cfg.wait
        while time.monotonic() < deadline:
            feed.drain(min(0.2, max(deadline - time.monotonic(), 0.0)))
        feed.drain()
        feed.close()
    doc = view.snapshot()
    doc["telemetry_dropped"] = feed.dropped
    return doc


def dashboard(zopts, cfg: MonitorConfig, stop: threading.Event) -> None:
    """A live terminal dashboard until ``stop`` (Ctrl-C)."""
    from rich.console import Console
    from rich.live import Live

    from curiosity_mapper.common.transport import open_session

    view = RunView(zopts.namespace, cfg.silent_after)
    console = Console()
    with open_session(zopts, stop=stop) as session:
        feed = _Feed(session, view, keys.telemetry_keys(zopts.namespace), cfg.queue_size)
        with Live(
            render(view.snapshot(), feed.dropped), console=console, refresh_per_second=4
        ) as live:
            while not stop.is_set():
                feed.drain(cfg.refresh)
                live.update(render(view.snapshot(), feed.dropped))
        feed.close()


def _fmt(value, spec: str = "") -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and spec:
        return format(value, spec)
    return str(value)


_STATE_STYLE = {"ok": "green", "waiting": "cyan", "silent": "bold yellow", "gone": "bold red"}


def _noise(noise: dict) -> str:
    """OU, or the parameter noise's current weight std and action distance."""
    kind = noise.get("kind")
    if kind is None or "param_sigma" not in noise:
        return kind or "-"
    dist = noise.get("param_distance")
    return f"{kind} {noise['param_sigma']:.3f}" + ("" if dist is None else f" d{dist:.2f}")


def _state(d: dict) -> str:
    return f"[{_STATE_STYLE[d['state']]}]{d['state']}[/]"


def _actors_table(actors: dict):
    from rich.table import Table

    table = Table(
        title="actors (last %: completeness of the last episode, ! = crashed)", expand=True
    )
    for col in (
        "id",
        "state",
        "step/s",
        "steps",
        "eps",
        "ver",
        "lag",
        "last %",
        "acts",
        "m",
        "return",
        "unack",
        "noise",
    ):
        table.add_column(col, justify="right" if col not in ("id", "state") else "left")
    for ident, a in actors.items():
        last = a["last_episode"]
        compl = last.get("completeness")
        table.add_row(
            ident,
            _state(a),
            _fmt(a["steps_per_s"], ".1f"),
            _fmt(a["steps"]),
            _fmt(a["episodes"]),
            _fmt(a["policy_version"]),
            _fmt(a["policy_lag"]),
            "-" if compl is None else f"{100 * compl:.1f}" + ("!" if last["crashed"] else ""),
            _fmt(last.get("actions")),
            _fmt(last.get("length_m"), ".1f"),
            _fmt(last.get("return"), ".1f"),
            _fmt(a["unacked_batches"]),
            _noise(a["noise"]),
        )
    return table


def _learner_table(lr: dict | None):
    from rich.table import Table

    table = Table(title="learner (fill: replay fill; critic / actor: losses)", expand=True)
    for col in (
        "state",
        "upd/s",
        "updates",
        "ver",
        "replay",
        "fill",
        "critic",
        "actor",
        "rej",
        "gaps",
    ):
        table.add_column(col, justify="left" if col == "state" else "right")
    if lr is not None:
        losses = lr.get("losses") or {}
        table.add_row(
            _state(lr),
            _fmt(lr["updates_per_s"], ".1f"),
            _fmt(lr["updates"]),
            _fmt(lr["policy_version"]),
            _fmt(lr["replay_size"]),
            "-" if lr["replay_fill"] is None else f"{100 * lr['replay_fill']:.2f} %",
            _fmt(losses.get("losses/critic"), ".4f"),
            _fmt(losses.get("losses/actor"), ".4f"),
            _fmt(lr["rejected"]),
            _fmt(lr["gaps"]),
        )
    return table


def _slam_table(services: dict):
    from rich.table import Table

    table = Table(title="SLAM services", expand=True)
    for col in ("id", "state", "sessions", "upd/s", "req/s", "p50 ms", "p99 ms", "rej"):
        table.add_column(col, justify="left" if col in ("id", "state") else "right")
    for ident, s in services.items():
        table.add_row(
            ident,
            _state(s),
            _fmt(s["sessions"]),
            _fmt(s["updates_per_s"], ".1f"),
            _fmt(s["requests_per_s"], ".1f"),
            _fmt(s["latency_ms_p50"], ".1f"),
            _fmt(s["latency_ms_p99"], ".1f"),
            _fmt(s["rejected"]),
        )
    return table


def render(doc: dict, dropped: int = 0):
    """The dashboard for one snapshot (rich renderables): a table per role."""
    from rich.console import Group

    alive = ", ".join(f"{role}: {' '.join(ids)}" for role, ids in doc["alive"].items())
    return Group(
        _actors_table(doc["actors"]),
        _learner_table(doc["learner"]),
        _slam_table(doc["slam"]),
        f"namespace [bold]{doc['namespace']}[/]  alive: {alive or 'nobody'}  "
        f"undecodable telemetry: {doc['telemetry_undecodable']}  dropped: {dropped}",
    )


def describe(payload: bytes) -> str:
    """One line for ``--raw``: the decoded message with arrays summarised."""
    try:
        msg = decode(payload)
    except CodecError as exc:
        return f"<{len(payload)} bytes, not a curiosity-mapper message: {exc}>"

    def short(v):
        if isinstance(v, np.ndarray):
            return f"<{v.dtype} {tuple(v.shape)}>"
        if isinstance(v, dict):
            return {k: short(x) for k, x in v.items()}
        if isinstance(v, list) and len(v) > 8:
            return f"<list of {len(v)}>"
        return v

    return f"{msg.kind} {json.dumps(short(msg.fields), default=str)}"


def raw(zopts, key_expr: str, stop: threading.Event, out=sys.stdout, limit: int = 0) -> int:
    """Print every message on ``key_expr`` (decoded) until ``stop`` or ``limit``."""
    from curiosity_mapper.common.transport import open_session

    q: queue.Queue = queue.Queue(maxsize=10_000)

    def on_sample(sample) -> None:
        with contextlib.suppress(queue.Full):  # telemetry may drop; the run never waits
            q.put_nowait((str(sample.key_expr), sample.payload.to_bytes()))

    printed = 0
    with open_session(zopts, stop=stop) as session:
        sub = session.declare_subscriber(key_expr, on_sample)
        while not stop.is_set() and not (limit and printed >= limit):
            try:
                key, payload = q.get(timeout=0.2)
            except queue.Empty:
                continue
            print(f"{time.strftime('%H:%M:%S')} {key} {describe(payload)}", file=out, flush=True)
            printed += 1
        sub.undeclare()
    return printed


def save_map(zopts, cfg: MonitorConfig, actor_id: str, out: Path) -> dict:
    """Ask the actor's SLAM service for its current map; draw it with the
    estimated trajectory."""

    view = RunView(zopts.namespace, cfg.silent_after)
    with _answering_session(zopts, cfg.wait) as session:
        feed = _Feed(session, view, [keys.actor_status(zopts.namespace, actor_id)], cfg.queue_size)
        deadline = time.monotonic() + cfg.wait
        while ("actor", actor_id) not in view.status and time.monotonic() < deadline:
            feed.drain(0.2)
        feed.close()
        if ("actor", actor_id) not in view.status:
            raise RunFailed(
                f"no status from actor '{actor_id}' within {cfg.wait} s "
                f"in namespace '{zopts.namespace}'"
            )
        slam = view.status[("actor", actor_id)][1].get("slam") or {}
        if slam.get("mode") != "remote":
            raise RunFailed(
                f"actor '{actor_id}' runs its SLAM in-process "
                f"({slam.get('mode', 'unknown')}); only a SLAM service's map can "
                "be fetched"
            )
        replies = list(
            session.get(
                keys.slam_rpc(zopts.namespace, slam["service"]),
                payload=encode("slam.map", session=slam["session"]),
                timeout=10.0,
            )
        )
    reply = next((r for r in replies if r.ok is not None), None)
    if reply is None:
        reason = (
            replies[0].err.payload.to_bytes().decode(errors="replace") if replies else "no reply"
        )
        raise RunFailed(f"SLAM service '{slam['service']}' gave no map: {reason}")
    msg = decode(reply.ok.payload.to_bytes(), expect="slam.map_reply")
    return {
        "actor": actor_id,
        "service": slam["service"],
        "session": slam["session"],
        **draw_map(msg.fields, out, f"{actor_id}: SLAM map ({slam['service']})"),
    }


def draw_map(fields: dict, out: Path, title: str) -> dict:
    from curiosity_mapper.common.render import save_counts_png

    traj = fields.get("trajectory")
    save_counts_png(
        out,
        fields["hits"],
        fields["visits"],
        fields["resolution"],
        fields["origin"],
        fields["occupied_threshold"],
        fields["pose"],
        traj,
        title,
    )
    return {
        "picture": str(out),
        "known_cells": int((fields["visits"] > 0).sum()),
        "trajectory_poses": 0 if traj is None else int(len(traj)),
    }
