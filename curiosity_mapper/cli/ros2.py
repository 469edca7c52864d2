"""``ros2 sim|slam|explore``: the project's parts as ROS 2 nodes over rmw_zenoh."""

from __future__ import annotations

import argparse
import functools

from curiosity_mapper.common.config import add_arguments, from_namespace

NODES = {
    "sim": ("the simulator as a ROS 2 robot: /scan, /odom, /tf, /clock; obeys /cmd_vel", "sim"),
    "slam": ("the RBPF as a ROS 2 SLAM node: /scan + /odom in, /map and map -> odom out", "slam"),
    "explore": ("any policy as a ROS 2 exploration node: /scan, /odom, /map, /tf in, /cmd_vel out",
                "explore"),
}  # fmt: skip


def add_commands(commands) -> None:
    commands.add("ros2", "ROS 2 nodes over rmw_zenoh (sim, slam, explore)", _add_nodes)


def _module(name: str):
    import importlib

    return importlib.import_module(f"curiosity_mapper.ros2.{name}")


_CONFIGS = {"sim": "SimNodeConfig", "slam": "SlamNodeConfig", "explore": "ExploreNodeConfig"}


def _add_nodes(p: argparse.ArgumentParser) -> None:
    from curiosity_mapper.common.ros2.session import DEFAULT_ROUTER

    sub = p.add_subparsers(dest="node", required=True, metavar="NODE")
    for name, (help_text, module) in NODES.items():
        q = sub.add_parser(
            name,
            help=help_text,
            description=help_text + ". ROS_DOMAIN_ID picks the domain (default 0).",
        )
        q.add_argument(
            "--connect",
            default=DEFAULT_ROUTER,
            metavar="ENDPOINT",
            help=f"the Zenoh router (rmw_zenohd) to join (default {DEFAULT_ROUTER})",
        )
        add_arguments(q, getattr(_module(module), _CONFIGS[name]))
        q.set_defaults(handler=functools.partial(_run, name))


def _run(name: str, args: argparse.Namespace) -> None:
    from curiosity_mapper.common.process import serve_role

    module = _module(name)
    cfg = from_namespace(getattr(module, _CONFIGS[name]), args)
    serve_role(lambda stop: module.main(cfg, args.connect, stop))
