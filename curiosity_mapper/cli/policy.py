"""``policy info FILE``: what a policy, checkpoint or explorer file says about how it was made."""

from __future__ import annotations

import json
from pathlib import Path

from curiosity_mapper.cli.base import add_json


def add_commands(commands) -> None:
    commands.add("policy", "what a policy or checkpoint file carries (policy info FILE)", _add)


def _add(p) -> None:
    sub = p.add_subparsers(dest="policy_command", required=True, metavar="ACTION")
    info = sub.add_parser("info", help="reward, observation spec, network, noise, guide, training")
    info.add_argument(
        "file", type=Path, metavar="FILE", help="a policy (.pt), checkpoint or explorer file"
    )
    add_json(info)
    p.set_defaults(handler=_run)


# What a file written by this version carries, by the key policy info reports it under.
EXPECTED = ("config", "code_version", "updates")


# What an explorer file written by train-explorer carries in its meta.
EXPLORER_EXPECTED = ("config", "train_config", "code_version", "data", "fit")


def card(path: Path) -> dict:
    """The file's description: what made it, and which of that it lacks
    (files written before configurations were embedded lack them)."""
    import torch

    from curiosity_mapper.actors.explorer import is_explorer_file
    from curiosity_mapper.common.policy import load_policy

    if is_explorer_file(path):
        return explorer_card(path)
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


def explorer_card(path: Path) -> dict:
    """An explorer file's description (``train-explorer``'s): its configuration,
    rule, chooser, model, data, fit and validation."""
    from curiosity_mapper.actors.explorer import load_explorer
    from curiosity_mapper.actors.explorer.scorer import EXPLORER_FORMAT

    _, meta = load_explorer(path)  # refuses a file of another format or features
    config = meta.get("train_config") or {}
    data, fit = meta.get("data") or {}, meta.get("fit") or {}
    validation = meta.get("validation") or {}
    out = {
        "file": str(path),
        "kind": "explorer",
        "format": EXPLORER_FORMAT,  # load_explorer refuses any other
        "config_name": meta.get("config"),
        "description": config.get("description"),
        "rule": meta["rule"],
        "chooser": meta["chooser"],
        "model": {
            "hidden": meta["hidden"],
            "crops": meta.get("crops"),
            "features": meta["features"],
        },
        "training": {
            "flats": data.get("flats"),
            "samples": fit.get("samples"),
            "held_out": fit.get("held_out"),
            "held_accuracy": (fit.get("last") or {}).get("held_accuracy"),
        },
        "validation": {
            k: validation[k] for k in ("worlds", "vs_nearest", "vs_info_gain") if k in validation
        }
        or None,
        "seed": (config.get("run") or {}).get("seed"),
        "code_version": meta.get("code_version"),
        "config": config or None,
    }
    out["lacks"] = sorted(k for k in EXPLORER_EXPECTED if k not in meta)
    return out


def _run(args) -> None:
    info = card(args.file)
    if args.json:
        print(json.dumps(info), flush=True)
        return
    if info["kind"] == "explorer":
        _print_explorer(info)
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
    lacks = "was written before files carried their configuration: it lacks"
    _print_card(info, rows, lacks)


def _print_card(info: dict, rows: list[tuple[str, object]], lacks: str) -> None:
    """The card's rows, aligned; then what it lacks and its description."""
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    if info["lacks"]:
        print(f"\n{info['file']} {lacks} {', '.join(info['lacks'])}.")
    if info["description"]:
        print(f"\n{info['description']}")


def _short(section: dict | None) -> str:
    if not section:
        return "-"
    return ", ".join(f"{k}={v}" for k, v in section.items())


def _print_explorer(info: dict) -> None:
    model, training, validation = info["model"], info["training"], info["validation"] or {}
    vs = validation.get("vs_info_gain")
    rows = [
        ("file", f"{info['file']} ({info['kind']}, {info['format']})"),
        ("configuration", info["config_name"] or "-"),
        ("rule", _short(info["rule"])),
        ("chooser", _short(info["chooser"])),
        ("model", f"RegionNet, hidden {model['hidden']}, crops {model['crops']}, "
                  f"{len(model['features'])} features"),
        ("training", _short({k: v for k, v in training.items() if v is not None})),
        ("validation", f"{validation['worlds']}: path to 95 % {vs['ratio']} {vs['ci95']} x "
                       "info-gain" if vs else "-"),
        ("seed", "-" if info["seed"] is None else info["seed"]),
        ("code version", info["code_version"] or "-"),
    ]  # fmt: skip
    _print_card(info, rows, "lacks")
