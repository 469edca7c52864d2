"""The one place a Zenoh session is configured and opened.

Defaults keep a run on this machine: peer mode, multicast scouting off, and
only the endpoints given. ``--connect tcp/HOST:PORT`` joins a router (or a
peer that listens); ``--listen`` opens an endpoint of our own.
"""

from __future__ import annotations

import argparse
import json
import logging
import queue
import re
import socket
from dataclasses import dataclass, field

import zenoh

from curiosity_mapper.common.config import add_arguments, from_namespace, param
from curiosity_mapper.common.errors import Stopped

log = logging.getLogger("zenoh")


@dataclass
class ZenohOptions:
    """How a role joins the Zenoh network."""

    mode: str = param(
        "",
        "zenoh mode (default: client when --connect is given, a router routing for its "
        "clients; else peer)",
        choices=["peer", "client", "router"],
    )
    connect: list[str] = param(
        [], "endpoint to connect to, e.g. tcp/127.0.0.1:7447", metavar="ENDPOINT"
    )
    listen: list[str] = param(
        [], "endpoint to listen on, e.g. tcp/127.0.0.1:7447", metavar="ENDPOINT"
    )
    namespace: str = param("cm", "key prefix of this run; runs with different ones never mix")
    multicast_scouting: bool = param(False, "discover peers by UDP multicast (off: loopback-safe)")
    config_file: str = param(
        "",
        "a zenoh json5 config file applied first (TLS, ACL, users)",
        flag="--zenoh-config",
        metavar="FILE",
    )

    def __post_init__(self) -> None:
        from curiosity_mapper.common.keys import check_namespace

        if not self.mode:
            self.mode = "client" if self.connect else "peer"
        check_namespace(self.namespace)


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    add_arguments(parser, ZenohOptions)


def options_from_args(args: argparse.Namespace) -> ZenohOptions:
    return from_namespace(ZenohOptions, args)


def zenoh_config(opts: ZenohOptions) -> zenoh.Config:
    conf = zenoh.Config.from_file(opts.config_file) if opts.config_file else zenoh.Config()
    conf.insert_json5("mode", json.dumps(opts.mode))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(opts.multicast_scouting)))
    if opts.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(opts.connect)))
        # A role may start before the one it connects to: keep trying instead of
        # failing (a client's open() returns once connected; a peer's at once).
        conf.insert_json5("connect/timeout_ms", '{"router": -1, "peer": -1, "client": -1}')
        conf.insert_json5(
            "connect/exit_on_failure", '{"router": false, "peer": false, "client": false}'
        )
        retry = {"period_init_ms": 200, "period_max_ms": 2000, "period_increase_factor": 2}
        conf.insert_json5("connect/retry", json.dumps(retry))
    if opts.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(opts.listen)))
    elif opts.mode != "router":
        conf.insert_json5("listen/endpoints", "[]")  # a peer listens only when asked
    return conf


def login_name(opts: ZenohOptions) -> str:
    """The user this session logs in as (``--zenoh-config``'s usrpwd), or ''."""
    if not opts.config_file:
        return ""
    try:
        user = json.loads(
            zenoh.Config.from_file(opts.config_file).get_json("transport/auth/usrpwd/user")
        )
    except (zenoh.ZError, ValueError):
        return ""
    return user if isinstance(user, str) else ""


def access_hint(opts: ZenohOptions, flows: list[tuple[str, str]]) -> str:
    """For a wait that ended with nothing: the flows (message kind, key) that
    a router's access control may have refused this login, or '' when the
    session logs in as nobody."""
    user = login_name(opts)
    if not user:
        return ""
    said = "; ".join(f"{kind} on {key}" for kind, key in flows)
    return (
        f" (or the router's access control refuses login '{user}' one of: {said}; "
        "`curiosity-mapper acl` writes the rules each role needs)"
    )


WAIT_SLICE_S = 1.0  # a role waiting for its router looks at its stop event this often


def open_session(
    opts: ZenohOptions, connect_timeout: float | None = None, stop=None
) -> zenoh.Session:
    """Open a session (inside the process that uses it: zenoh does not survive fork).
    With --connect in client mode this waits until the endpoint answers: for
    good, or ``connect_timeout`` seconds, after which it raises zenoh.ZError.
    While it waits for good, a ``stop`` event (a role's) that is set ends the
    wait within :data:`WAIT_SLICE_S` with :class:`~curiosity_mapper.common.
    errors.Stopped`: zenoh's open blocks in native code, where no signal
    handler runs, so the wait goes in slices."""
    waits = bool(opts.connect) and opts.mode == "client"
    if waits:
        wait = "until it is up" if connect_timeout is None else f"up to {connect_timeout:.0f} s"
        log.info("connecting to %s (waiting %s)", ", ".join(opts.connect), wait)
    if connect_timeout is not None or stop is None or not waits:
        return zenoh.open(_session_config(opts, connect_timeout))
    while True:
        if stop.is_set():
            raise Stopped(f"stopped while waiting for {', '.join(opts.connect)}")
        try:
            return zenoh.open(_session_config(opts, WAIT_SLICE_S))
        except zenoh.ZError as exc:
            if "Unable to connect" not in str(exc):  # not the wait: a bad config, a refusal
                raise


def _session_config(opts: ZenohOptions, connect_timeout: float | None) -> zenoh.Config:
    conf = zenoh_config(opts)
    if opts.connect and connect_timeout is not None:
        ms = max(int(connect_timeout * 1000), 1)
        conf.insert_json5(
            "connect/timeout_ms", json.dumps({"router": ms, "peer": ms, "client": ms})
        )
        conf.insert_json5(
            "connect/exit_on_failure", '{"router": true, "peer": true, "client": true}'
        )
    return conf


def zenoh_reason(exc: Exception) -> str:
    """A Zenoh error's message for a user: without the Rust source location
    (``... at /root/.cargo/.../orchestrator.rs:388.``) it ends with, or that
    a nested one carries inside."""
    return re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(exc)).rstrip()


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A port the OS says is free now (for tests and the local launcher)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


@dataclass
class LocalEndpoint:
    """A loopback router endpoint for a single-machine run."""

    port: int = field(default_factory=free_tcp_port)

    @property
    def endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.port}"


class QueryInbox:
    """Queries taken in on Zenoh's threads and answered on the owner's.

    A queryable's callback must never block, so :meth:`callback` only
    enqueues; a full inbox drops the query (its client times out and asks
    again) and counts it. The owner's loop takes them one at a time (:meth:`take`)
    and answers with :func:`answer`."""

    def __init__(self, maxsize: int = 1024) -> None:
        self.queue: queue.Queue = queue.Queue(maxsize=maxsize)
        self.dropped = 0

    def callback(self, kind: str = ""):
        def on_query(query) -> None:  # zenoh thread: never block
            try:
                self.queue.put_nowait((kind, query))
            except queue.Full:
                self.dropped += 1

        return on_query

    def take(self, timeout: float):
        """(kind, query, payload bytes), or None after ``timeout`` seconds."""
        try:
            kind, query = self.queue.get(timeout=timeout)
        except queue.Empty:
            return None
        return kind, query, query.payload.to_bytes() if query.payload is not None else b""

    def empty(self) -> bool:
        return self.queue.empty()

    def qsize(self) -> int:
        return self.queue.qsize()


def answer(query, ok: bool, reply: bytes, attachment: bytes | None = None) -> None:
    """Reply to a query: the payload (and ``attachment``) on success, an error
    reply otherwise."""
    if ok:
        query.reply(query.key_expr, reply, attachment=attachment)
    else:
        query.reply_err(reply)
