"""Joining a ROS 2 graph: a Zenoh client of the router (rmw_zenohd) and the domain.

rmw_zenohd does not relay between peers, but always routes for its clients,
so a node built on zenoh-python is a client. Timestamping is on (rmw_zenoh's
session default; a transient-local AdvancedPublisher needs it), multicast
scouting off: the router is the one endpoint given.
"""

from __future__ import annotations

import json
import os

import zenoh

from curiosity_mapper.common.errors import ConfigError, RunFailed

DEFAULT_ROUTER = "tcp/localhost:7447"
CONNECT_TIMEOUT_MS = 5000


class RouterUnreachable(RunFailed):
    """No Zenoh router answered at the endpoint given."""


def domain_id(environ=os.environ) -> int:
    """``ROS_DOMAIN_ID`` (0 when unset or empty, as rmw_zenoh maps the default)."""
    text = environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    if not text.isdigit() or int(text) > 232:
        raise ConfigError(f"ROS_DOMAIN_ID must be a number 0..232, got {text!r}")
    return int(text)


def client_config(endpoint: str, timeout_ms: int = CONNECT_TIMEOUT_MS) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("connect/timeout_ms", json.dumps({"client": timeout_ms}))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("timestamping/enabled", json.dumps({"client": True}))
    conf.insert_json5("transport/shared_memory/enabled", "false")
    return conf


def open_client(endpoint: str, timeout_ms: int = CONNECT_TIMEOUT_MS) -> zenoh.Session:
    """A session connected to the router, or :class:`RouterUnreachable` naming it."""
    try:
        conf = client_config(endpoint, timeout_ms)
    except zenoh.ZError as exc:
        raise ConfigError(f"bad router endpoint {endpoint!r}: {exc}") from exc
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        raise RouterUnreachable(
            f"no Zenoh router at {endpoint} (is rmw_zenohd running?): {str(exc).split(' at ')[0]}"
        ) from exc
