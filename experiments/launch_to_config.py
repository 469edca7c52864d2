"""A past run's configuration as a TOML file that ``train --config`` reruns.

Runs from before named configurations recorded every role's command line in
their ``launches.jsonl``. This reads the first launch, parses each role's
flags with today's parsers and writes the configuration they amount to (the
run's budget, seed and actor count from the actors' and learner's flags).
A run that used an option since removed is named with the option and the
commit to rerun it at (its ``wall_time`` says when it ran).

    python experiments/launch_to_config.py results/general/run21/s0/launches.jsonl \
        --name run21-s0 --out /tmp/run21-s0.toml
    curiosity-mapper train --local --config /tmp/run21-s0.toml
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from curiosity_mapper.cli.roles import parse_role
from curiosity_mapper.common.config import from_dict, to_dict
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.run_config import TrainConfig, as_toml

PER_PROCESS = {"actor": ("actor_id", "seed", "max_steps", "max_episodes", "report")}


def config_of(launch: dict, name: str) -> TrainConfig:
    """The configuration one recorded launch amounts to."""
    argv = launch["argv"]
    actors = sorted(k for k in argv if k.startswith("actor"))
    try:
        parsed = {k: to_dict(parse_role(v[0], v[1:])[0]) for k, v in argv.items() if k != "router"}
    except ConfigError as exc:
        raise SystemExit(
            f"{name}: its command line no longer parses ({exc}): it used an option since "
            "removed (docs/log/removed-options.md); rerun it at the commit it ran at"
        ) from None
    first = parsed[actors[0]]
    budget_key = "max_steps" if first["max_steps"] else "max_episodes"
    budget = sum(parsed[a][budget_key] for a in actors)
    learner = parsed["learner"]
    actor = {k: v for k, v in first.items() if k not in PER_PROCESS["actor"]}
    run = {
        "actors": len(actors),
        "seed": learner["seed"],
        "out": learner["out"],
        ("steps" if budget_key == "max_steps" else "episodes"): budget,
    }
    return from_dict(
        TrainConfig,
        {"name": name, "run": run, "actor": actor, "learner": learner, "slam": parsed["slam"]},
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("launches", type=Path, help="a run's launches.jsonl")
    parser.add_argument("--name", required=True, help="the configuration's name")
    parser.add_argument("--out", type=Path, required=True, help="the TOML file to write")
    args = parser.parse_args()
    launch = json.loads(args.launches.read_text().splitlines()[0])
    args.out.write_text(as_toml(config_of(launch, args.name)))
    print(args.out)


if __name__ == "__main__":
    main()
