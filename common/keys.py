"""Every Zenoh key expression of the project, built under a run namespace.

Nothing else in the code spells a key by hand. Layout::

    <ns>/alive/<role>/<id>          liveliness tokens (role: slam, learner, actor, ...)
    <ns>/slam/<service_id>/rpc      SLAM service queryable (request/reply)
"""

from __future__ import annotations

import re

ROLES = ("slam", "learner", "actor", "serve", "monitor", "launcher")
_SEGMENT = re.compile(r"^[A-Za-z0-9_.\-]+$")


def check_namespace(namespace: str) -> str:
    """A namespace is one or more plain segments separated by '/' (no wildcards)."""
    parts = namespace.split("/")
    if not namespace or not all(_SEGMENT.match(p) for p in parts):
        raise ValueError(
            f"bad namespace '{namespace}': use letters, digits, '_', '-', '.' and '/' between parts"
        )
    return namespace


def check_id(value: str, what: str = "id") -> str:
    if not _SEGMENT.match(value or ""):
        raise ValueError(f"bad {what} '{value}': use letters, digits, '_', '-', '.'")
    return value


def alive(ns: str, role: str, ident: str) -> str:
    if role not in ROLES:
        raise ValueError(f"unknown role '{role}'")
    return f"{ns}/alive/{role}/{check_id(ident)}"


def alive_pattern(ns: str, role: str = "*") -> str:
    return f"{ns}/alive/{role}/*"


def parse_alive(key: str) -> tuple[str, str]:
    """(role, id) of a liveliness key."""
    parts = str(key).split("/")
    return parts[-2], parts[-1]


def slam_rpc(ns: str, service_id: str) -> str:
    return f"{ns}/slam/{check_id(service_id, 'service id')}/rpc"
