"""``policy info FILE``: what a policy or checkpoint file says about how it was made."""

from __future__ import annotations

import json
from pathlib import Path

from curiosity_mapper.cli.base import add_json


def add_commands(commands) -> None:
    commands.add("policy", "what a policy or checkpoint file carries (policy info FILE)", _add)


def _add(p) -> None:
    sub = p.add_subparsers(dest="policy_command", required=True, metavar="ACTION")
    info = sub.add_parser("info", help="reward, observation spec, network, noise, guide, training")
    info.add_argument("file", type=Path, metavar="FILE", help="a policy (.pt) or checkpoint file")
    add_json(info)
    p.set_defaults(handler=_run)


# What a file written by this version carries, by the key policy info reports it under.
EXPECTED = ("config", "code_version", "updates")


def card(path: Path) -> dict:
    """The file's description: what made it, and which of that it lacks
    (files written before configurations were embedded lack them)."""
    import torch

    from curiosity_mapper.common.policy import load_policy

    _, meta = load_policy(path)  # refuses what is not a policy or checkpoint, by name
    blob = torch.load(path, map_location="cpu", weights_only=False)
    counters = blob.get("counters") or {}
    config = meta.get("config") or {}
    actor = config.get("actor") or {}
    env = actor.get("env") or {}
    trained = meta.get("trained") or {}  # what the first policy files said of their run
    run = config.get("run") or {}
    out = {
        "file": str(path),
        "kind": "checkpoint" if "ddpg" in blob else "policy",
        "format": meta.get("format", blob.get("format")),
        "config_name": config.get("name"),
        "description": config.get("description"),
        "reward": env.get("reward", trained.get("reward")),
        "world": env.get("world", trained.get("world")),
        "start": env.get("start", trained.get("start")),
        "observation_spec": meta["spec"],
        "network": {
            "obs_dim": meta["obs_dim"],
            "hidden": meta["hidden"],
            "layers": meta["layers"],
            "action": meta.get("action"),
        },
        "noise": actor.get("noise"),
        "guide": actor.get("guide"),
        "training": {
            "updates": meta.get("updates", counters.get("updates")),
            "policy_version": meta.get("policy_version"),
            "transitions": meta.get("transitions", counters.get("inserted")),
            "episodes": meta.get("episodes", counters.get("episodes", trained.get("episodes"))),
            "budget": {k: run[k] for k in ("episodes", "steps") if run.get(k)} or None,
        },
        "seed": run.get("seed", (config.get("learner") or {}).get("seed")),
        "code_version": meta.get("code_version"),
        "config": config or None,
    }
    lacks = [k for k in EXPECTED if k not in meta and not (k == "updates" and counters)]
    lacks += [k for k in ("reward", "noise", "guide", "seed") if out[k] is None]
    out["lacks"] = sorted(set(lacks))
    return out


def _run(args) -> None:
    info = card(args.file)
    if args.json:
        print(json.dumps(info), flush=True)
        return
    spec = info["observation_spec"]
    net = info["network"]
    parts = [f"{k}={v}" for k, v in spec.items() if v not in (0, 0.0, None)]
    rows = [
        ("file", f"{info['file']} ({info['kind']}, {info['format']})"),
        ("configuration", info["config_name"] or "-"),
        ("reward", info["reward"] or "-"),
        ("world / start", f"{info['world'] or '-'} / {info['start'] or '-'}"),
        ("observation", f"{net['obs_dim']} inputs: " + ", ".join(parts)),
        ("network", f"{net['layers']} x {net['hidden']} ReLU -> (sigmoid v, tanh w)"),
        ("noise", _short(info["noise"])),
        ("guide", _short(info["guide"])),
        ("training", _short({k: v for k, v in info["training"].items() if v is not None})),
        ("seed", "-" if info["seed"] is None else info["seed"]),
        ("code version", info["code_version"] or "-"),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    if info["lacks"]:
        print(
            f"\n{info['file']} was written before files carried their configuration: it lacks "
            f"{', '.join(info['lacks'])}."
        )
    if info["description"]:
        print(f"\n{info['description']}")


def _short(section: dict | None) -> str:
    if not section:
        return "-"
    return ", ".join(f"{k}={v}" for k, v in section.items())
