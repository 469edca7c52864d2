"""One id, one process: a role claims its id with a liveliness token.

Every process is an *incarnation* of its id: ``<start ms>-<host>-<pid>``,
which orders incarnations by start time and says where each one runs. A
process looks for another token under its id before it serves anything
(:func:`ensure_free`), declares ``<ns>/alive/<role>/<id>/<incarnation>`` once
it serves (so a token still means "answers"; :func:`claim`), and looks once
more after a short settle:
two processes started at the same moment both see both tokens then, and the
younger one (later start, then the larger incarnation) gives way. So the
second of two processes started with the same ``--id`` refuses to start
with an error that names the live one; the learner's ingest refuses batches
from a second live incarnation of an actor id (learner/ingest.py) for the
case where no claim could see the other (a partitioned router).
"""

from __future__ import annotations

import datetime
import os
import re
import socket
import time

from curiosity_mapper.common import keys
from curiosity_mapper.common.errors import ConfigError

SETTLE_S = 0.5  # a token declared elsewhere reaches every router within this


class IdTaken(ConfigError):
    """Another live process holds this role and id."""


def host_name() -> str:
    """This machine's name as a key segment (at most 40 characters)."""
    return re.sub(r"[^A-Za-z0-9_.\-]", "-", socket.gethostname())[:40] or "host"


def new_incarnation() -> str:
    return f"{int(time.time() * 1000)}-{host_name()}-{os.getpid()}"


def describe(incarnation: str) -> str:
    """``pid 123 on host h, up since 12:00:01 UTC`` for an incarnation."""
    start, _, rest = incarnation.partition("-")
    host, _, pid = rest.rpartition("-")
    try:
        since = datetime.datetime.fromtimestamp(int(start) / 1000, datetime.UTC)
    except (ValueError, OverflowError):
        return f"incarnation {incarnation}"
    return f"pid {pid} on host {host}, up since {since:%Y-%m-%d %H:%M:%S} UTC"


def _order(incarnation: str) -> tuple[int, str]:
    start = incarnation.partition("-")[0]
    return (int(start) if start.isdigit() else 0, incarnation)


def holders(session, ns: str, role: str, ident: str, timeout: float = 2.0) -> list[str]:
    """The incarnations holding ``role``/``ident`` now, oldest first."""
    found = set()
    for reply in session.liveliness().get(keys.alive_pattern(ns, role, ident), timeout=timeout):
        if reply.ok is not None:
            found.add(keys.parse_alive(ns, str(reply.ok.key_expr))[2])
    return sorted(found, key=_order)


def ensure_free(session, ns: str, role: str, ident: str) -> None:
    """:class:`IdTaken` naming the live holder of ``role``/``ident``, if any.
    A role calls it before it serves anything, and :func:`claim` once it
    serves: a token then means the process answers."""
    live = holders(session, ns, role, ident)
    if live:
        raise IdTaken(_taken(ns, role, ident, live[0]))


def claim(session, ns: str, role: str, ident: str, incarnation: str | None = None):
    """Declare this process's token for ``role``/``ident``: (token,
    incarnation), or :class:`IdTaken` naming the live holder (the older of
    two that started at the same moment keeps the id)."""
    incarnation = incarnation or new_incarnation()
    ensure_free(session, ns, role, ident)
    token = session.liveliness().declare_token(keys.alive(ns, role, ident, incarnation))
    time.sleep(SETTLE_S)
    older = [i for i in holders(session, ns, role, ident) if _order(i) < _order(incarnation)]
    if older:
        token.undeclare()
        raise IdTaken(_taken(ns, role, ident, older[0]))
    return token, incarnation


def _taken(ns: str, role: str, ident: str, holder: str) -> str:
    flag = {"slam": "--service-id", "serve": "--server-id"}.get(role, "--id")
    return (
        f"{role} id '{ident}' is already live in namespace '{ns}' ({describe(holder)}): "
        f"start this one with another {flag}, or stop that one first"
    )


class LiveIncarnations:
    """The live incarnations of one role's ids, from its liveliness tokens
    (history first, then every change)."""

    def __init__(self, session, ns: str, role: str) -> None:
        import threading

        import zenoh

        self.ns = ns
        self._lock = threading.Lock()
        self._live: dict[str, set[str]] = {}
        self._put = zenoh.SampleKind.PUT

        def on_token(sample) -> None:
            try:
                _, ident, incarnation = keys.parse_alive(ns, str(sample.key_expr))
            except ConfigError:
                return
            with self._lock:
                held = self._live.setdefault(ident, set())
                if sample.kind == self._put:
                    held.add(incarnation)
                else:
                    held.discard(incarnation)

        self._sub = session.liveliness().declare_subscriber(
            keys.alive_pattern(ns, role), on_token, history=True
        )

    def holds(self, ident: str, incarnation: str) -> bool:
        """Whether ``incarnation`` of ``ident`` is live now."""
        with self._lock:
            return incarnation in self._live.get(ident, ())

    def close(self) -> None:
        self._sub.undeclare()
