"""Every Zenoh key expression of the project, built under a run namespace.

Nothing else in the code spells a key by hand. Layout::

    <ns>/alive/<role>/<id>          liveliness tokens (role: slam, learner, actor, ...)
    <ns>/slam/<service_id>/rpc      SLAM service queryable (request/reply)
    <ns>/slam/<service_id>/status   SLAM service telemetry (may drop)
    <ns>/learner/ingest             learner queryable: transition batches in, acks out
    <ns>/learner/weights            versioned actor weights (pub/sub, reliable)
    <ns>/learner/weights_query      learner queryable: the newest weights on request
    <ns>/learner/status             learner telemetry (may drop)
    <ns>/actor/<id>/episode         one summary per finished episode (telemetry)
    <ns>/actor/<id>/status          actor telemetry (may drop)
    <ns>/serve/<id>/act             policy server queryable: observations in, actions out
"""

from __future__ import annotations

import re

from curiosity_mapper.common.errors import ConfigError

ROLES = ("slam", "learner", "actor", "serve", "monitor", "launcher", "router")
_SEGMENT = re.compile(r"^[A-Za-z0-9_.\-]+$")


def check_namespace(namespace: str) -> str:
    """A namespace is one or more plain segments separated by '/' (no wildcards)."""
    parts = namespace.split("/")
    if not namespace or not all(_SEGMENT.match(p) for p in parts):
        raise ConfigError(
            f"bad namespace '{namespace}': use letters, digits, '_', '-', '.' and '/' between parts"
        )
    return namespace


def check_id(value: str, what: str = "id") -> str:
    if not _SEGMENT.match(value or ""):
        raise ConfigError(f"bad {what} '{value}': use letters, digits, '_', '-', '.'")
    return value


def alive(ns: str, role: str, ident: str) -> str:
    if role not in ROLES:
        raise ConfigError(f"unknown role '{role}'")
    return f"{ns}/alive/{role}/{check_id(ident)}"


def alive_pattern(ns: str, role: str = "*") -> str:
    return f"{ns}/alive/{role}/*"


def parse_alive(key: str) -> tuple[str, str]:
    """(role, id) of a liveliness key."""
    parts = str(key).split("/")
    return parts[-2], parts[-1]


def slam_rpc(ns: str, service_id: str) -> str:
    return f"{ns}/slam/{check_id(service_id, 'service id')}/rpc"


def slam_status(ns: str, service_id: str) -> str:
    return f"{ns}/slam/{check_id(service_id, 'service id')}/status"


def learner_ingest(ns: str) -> str:
    return f"{ns}/learner/ingest"


def learner_weights(ns: str) -> str:
    return f"{ns}/learner/weights"


def learner_weights_query(ns: str) -> str:
    return f"{ns}/learner/weights_query"


def learner_status(ns: str) -> str:
    return f"{ns}/learner/status"


def actor_episode(ns: str, actor_id: str) -> str:
    return f"{ns}/actor/{check_id(actor_id, 'actor id')}/episode"


def actor_status(ns: str, actor_id: str) -> str:
    return f"{ns}/actor/{check_id(actor_id, 'actor id')}/status"


def serve_act(ns: str, server_id: str) -> str:
    return f"{ns}/serve/{check_id(server_id, 'server id')}/act"


def telemetry_pattern(ns: str) -> str:
    """Everything under a namespace (``monitor --raw`` default)."""
    return f"{ns}/**"


def telemetry_keys(ns: str) -> list[str]:
    """What the monitor's dashboard subscribes to: status and episode telemetry
    only, never the weights (megabytes each) or the request/reply keys."""
    return [
        f"{ns}/actor/*/status",
        f"{ns}/actor/*/episode",
        learner_status(ns),
        f"{ns}/slam/*/status",
    ]
