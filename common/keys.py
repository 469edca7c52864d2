"""Every Zenoh key expression of the project, built under a run namespace.

Nothing else in the code spells a key by hand. Layout::

    <ns>/alive/<role>/<id>/<inc>    liveliness tokens (role: slam, learner, actor, ...;
                                    inc: the process's incarnation, common/presence.py)
    <ns>/slam/<service_id>/rpc      SLAM service queryable (request/reply)
    <ns>/slam/<service_id>/status   SLAM service telemetry (may drop)
    <ns>/learner/ingest             learner queryable: transition batches in, acks out
    <ns>/learner/weights            versioned actor weights (pub/sub, reliable)
    <ns>/learner/weights_query      learner queryable: the newest weights on request
    <ns>/learner/status             learner telemetry (may drop)
    <ns>/learner/explorer/jobs      explorer learner queryable: the next training flat to drive
    <ns>/learner/explorer/shards    explorer learner queryable: one episode's samples in, acks out
    <ns>/actor/<id>/episode         one summary per finished episode (telemetry)
    <ns>/actor/<id>/status          actor telemetry (may drop)
    <ns>/actor/<id>/state           the robot now: poses and scan, for live views (may drop)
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


class _Wildcard(str):
    """The one id that is not an id: ``ANY`` stands for every process of a role
    in the patterns the ACL (common/acl.py) is built from. A user's ``"*"`` is
    a plain str and is refused like any other bad id."""


ANY = _Wildcard("*")


def check_id(value: str, what: str = "id") -> str:
    if isinstance(value, _Wildcard):
        return value
    if not _SEGMENT.match(value or ""):
        raise ConfigError(f"bad {what} '{value}': use letters, digits, '_', '-', '.'")
    return value


def alive(ns: str, role: str, ident: str, incarnation: str) -> str:
    """The liveliness token of one process (``incarnation``) holding ``ident``."""
    if role not in ROLES:
        raise ConfigError(f"unknown role '{role}'")
    return f"{ns}/alive/{role}/{check_id(ident)}/{check_id(incarnation, 'incarnation')}"


def alive_pattern(ns: str, role: str = "*", ident: str = "*") -> str:
    """Every token of a role (or of one id of it)."""
    return f"{ns}/alive/{role}/{ident}/*"


def parse_alive(ns: str, key: str) -> tuple[str, str, str]:
    """(role, id, incarnation) of a liveliness key under ``ns``."""
    rest = str(key)[len(ns) + 1 :].split("/")
    if len(rest) != 4 or rest[0] != "alive" or not str(key).startswith(ns + "/"):
        raise ConfigError(f"not a liveliness key of namespace {ns}: {key}")
    return rest[1], rest[2], rest[3]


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


def explorer_jobs(ns: str) -> str:
    """Where an explorer collector asks which training flat to drive next."""
    return f"{ns}/learner/explorer/jobs"


def explorer_shards(ns: str) -> str:
    """Where an explorer collector sends one episode's samples (acked once durable)."""
    return f"{ns}/learner/explorer/shards"


def actor_episode(ns: str, actor_id: str) -> str:
    return f"{ns}/actor/{check_id(actor_id, 'actor id')}/episode"


def actor_status(ns: str, actor_id: str) -> str:
    return f"{ns}/actor/{check_id(actor_id, 'actor id')}/status"


def actor_state(ns: str, actor_id: str) -> str:
    return f"{ns}/actor/{check_id(actor_id, 'actor id')}/state"


def serve_act(ns: str, server_id: str) -> str:
    return f"{ns}/serve/{check_id(server_id, 'server id')}/act"


def telemetry_pattern(ns: str) -> str:
    """Everything under a namespace (``monitor --raw`` default)."""
    return f"{ns}/**"


def live_keys(ns: str) -> list[str]:
    """What the live view (``monitor --foxglove``) subscribes to: the
    telemetry and every actor's state."""
    return [*telemetry_keys(ns), f"{ns}/actor/*/state"]


def telemetry_keys(ns: str) -> list[str]:
    """What the monitor's dashboard subscribes to: status and episode telemetry
    only, never the weights (megabytes each) or the request/reply keys."""
    return [
        f"{ns}/actor/*/status",
        f"{ns}/actor/*/episode",
        learner_status(ns),
        f"{ns}/slam/*/status",
    ]
