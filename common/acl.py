"""Least privilege on the wire: each role's Zenoh access-control rules,
generated from the key functions of :mod:`~curiosity_mapper.common.keys`.

A run's router (``deploy/zenoh/router-auth.json5``) logs every session in
by user name; here each role login gets only the flows its process needs, so
the keys and the rules cannot drift apart. What a role may do is said in six
verbs, each turned into the Zenoh messages it takes on either side of the
router (ingress: from that session; egress: to it):

======== ======================================== ==============================
verb     ingress (the role sends)                 egress (the role receives)
======== ======================================== ==============================
publish  put, delete                              declare_subscriber
subscribe declare_subscriber                      put, delete
serve    declare_queryable, reply                 query
query    query                                    declare_queryable, reply
token    liveliness_token                         -
watch    declare_liveliness_subscriber,           liveliness_token
         liveliness_query
======== ======================================== ==============================

A publisher learns from the router which subscribers match (a declared
publisher sends nothing while it knows of none), and a querier which
queryables do: hence the declarations on the egress side.

Everything not granted is refused (``default_permission: deny``): an actor
login can neither put the learner's weights nor serve its ingest or the
SLAM rpc, whatever it declares.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from curiosity_mapper.common import keys
from curiosity_mapper.common.errors import ConfigError

VERBS = {
    "publish": (("put", "delete"), ("declare_subscriber",)),
    "subscribe": (("declare_subscriber",), ("put", "delete")),
    "serve": (("declare_queryable", "reply"), ("query",)),
    "query": (("query",), ("declare_queryable", "reply")),
    "token": (("liveliness_token",), ()),
    "watch": (("declare_liveliness_subscriber", "liveliness_query"), ("liveliness_token",)),
}
LOGINS = ("learner", "actor", "slam", "serve", "monitor", "client")


@dataclass(frozen=True)
class Grants:
    """Key expressions per verb (see the module docstring)."""

    publish: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    serve: tuple[str, ...] = ()
    query: tuple[str, ...] = ()
    token: tuple[str, ...] = ()
    watch: tuple[str, ...] = ()


def role_grants(ns: str) -> dict[str, Grants]:
    """What each role login may do in namespace ``ns``."""
    keys.check_namespace(ns)
    any_id = keys.ANY  # every process of a role logs in as that role
    alive_all = f"{ns}/alive/**"
    telemetry = tuple(keys.live_keys(ns))
    weights = keys.learner_weights(ns)
    return {
        "learner": Grants(
            publish=(weights, keys.learner_status(ns)),
            serve=(
                keys.learner_ingest(ns),
                keys.learner_weights_query(ns),
                keys.explorer_jobs(ns),
                keys.explorer_shards(ns),
            ),
            token=(_token(ns, "learner"),),
            watch=(alive_all,),
        ),
        "actor": Grants(
            publish=(
                keys.actor_status(ns, any_id),
                keys.actor_episode(ns, any_id),
                keys.actor_state(ns, any_id),
            ),
            subscribe=(weights,),
            query=(
                keys.learner_ingest(ns),
                keys.learner_weights_query(ns),
                keys.slam_rpc(ns, any_id),
                keys.explorer_jobs(ns),
                keys.explorer_shards(ns),
            ),
            token=(_token(ns, "actor"),),
            watch=(alive_all,),
        ),
        "slam": Grants(
            publish=(keys.slam_status(ns, any_id),),
            serve=(keys.slam_rpc(ns, any_id),),
            token=(_token(ns, "slam"),),
            watch=(alive_all,),
        ),
        "serve": Grants(
            serve=(keys.serve_act(ns, any_id),),
            subscribe=(weights,),
            query=(keys.learner_weights_query(ns),),
            token=(_token(ns, "serve"),),
            watch=(alive_all,),
        ),
        # Read-only: telemetry and the SLAM service's maps (its rpc), nothing
        # put, served or declared alive.
        "monitor": Grants(
            subscribe=telemetry,
            query=(keys.slam_rpc(ns, any_id),),
            watch=(alive_all,),
        ),
        # A robot or evaluation that asks a policy server for actions.
        "client": Grants(query=(keys.serve_act(ns, any_id),), watch=(f"{ns}/alive/serve/**",)),
    }


def _token(ns: str, role: str) -> str:
    return keys.alive_pattern(ns, role)


def acl_rules(ns: str) -> tuple[list[dict], list[dict], list[dict]]:
    """(rules, subjects, policies) of the router's ``access_control``."""
    rules, subjects, policies = [], [], []
    for login, grants in role_grants(ns).items():
        ids = []
        for verb, (ingress, egress) in VERBS.items():
            exprs = list(getattr(grants, verb))
            for flow, messages in (("ingress", ingress), ("egress", egress)):
                if exprs and messages:
                    rule_id = f"{login}-{verb}-{flow}"
                    rules.append(
                        {
                            "id": rule_id,
                            "permission": "allow",
                            "flows": [flow],
                            "messages": list(messages),
                            "key_exprs": exprs,
                        }
                    )
                    ids.append(rule_id)
        subjects.append({"id": login, "usernames": [login]})
        policies.append({"rules": ids, "subjects": [login]})
    return rules, subjects, policies


def read_credentials(path: str | Path) -> dict[str, str]:
    """``user:password`` lines (the router's dictionary file); a clear error
    for a missing file, a bad line or a role without a login."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise ConfigError(f"cannot read credentials {path}: {exc.strerror}") from exc
    users = {}
    for number, line in enumerate(lines, 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        user, sep, password = line.partition(":")
        if not sep or not user or not password:
            raise ConfigError(f"{path}:{number}: expected user:password")
        users[user] = password
    missing = [login for login in LOGINS if login not in users]
    if missing:
        raise ConfigError(f"{path}: no login for {', '.join(missing)} (one user per role)")
    return users


def router_config(
    ns: str,
    credentials: str | Path,
    router_user: str = "router",
    router_password: str = "change-me-router",
) -> dict:
    """The router's Zenoh config: every session logs in (``credentials``, one
    ``user:password`` per line) and each role login gets its rules only."""
    read_credentials(credentials)  # refuse a file the router could not use
    rules, subjects, policies = acl_rules(ns)
    return {
        "mode": "router",
        "transport": {
            "auth": {
                "usrpwd": {
                    "user": router_user,
                    "password": router_password,
                    "dictionary_file": str(credentials),
                }
            }
        },
        "access_control": {
            "enabled": True,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        },
    }


def render(config: dict, ns: str, credentials: str | Path) -> str:
    """The config as the JSON5 file the router reads, with a header saying
    how it was made and how to use it."""
    header = [
        "// Generated by `curiosity-mapper acl` from common/keys.py: do not edit by",
        "// hand, generate again (the keys and the rules must not drift apart).",
        f"//   curiosity-mapper acl --namespace {ns} --credentials {credentials} \\",
        "//       --out deploy/zenoh/router-auth.json5",
        "// The run's router on a network you do not trust: every session logs in",
        "// (user:password lines of the credentials file) and each role login may",
        "// do only what that role does (common/acl.py lists the flows). Combine",
        "// with router-tls.json5 (TLS endpoints) to encrypt the links too.",
        f"//   curiosity-mapper router --zenoh-config <this file> --namespace {ns} \\",
        "//       --listen tcp/0.0.0.0:7447",
    ]
    return "\n".join(header) + "\n" + json.dumps(config, indent=2) + "\n"
