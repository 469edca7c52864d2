"""Named configurations: they resolve to what made the shipped files, round
trip through their TOML, refuse bad input by name, and travel into every
file a run writes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from curiosity_mapper.cli import build_parser
from curiosity_mapper.cli.policy import card
from curiosity_mapper.cli.roles import parse_role
from curiosity_mapper.cli.train import resolve_train
from curiosity_mapper.common.config import read_toml
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.run_config import as_dict, as_toml, available, resolve
from curiosity_mapper.serial import train_serial

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
import stamp_shipped_policies as shipped  # noqa: E402

NAMED = ("quickstart", "paper", "general-curiosity", "general-oracle")


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k: v})
    return out


def test_the_shipped_configurations_are_there():
    assert set(NAMED) <= set(available())
    for name in NAMED:
        assert resolve(name).description, name


@pytest.mark.parametrize(
    "name, record",
    [
        ("general-oracle", "results/general/run21/s0/launches.jsonl"),
        ("general-curiosity", "results/general/run17/s1/launches.jsonl"),
    ],
)
def test_a_general_configuration_starts_the_run_that_made_its_shipped_file(name, record):
    # The recorded launch: every role's command line (the last flag winning,
    # as argparse reads it), ports and paths aside.
    launch = json.loads((ROOT / record).read_text().splitlines()[0])
    assert shipped.resolved_launch(name) == shipped.launched_configs(launch["argv"])
    # And no default drifted since: the actor config the run resolved then
    # agrees with today's on every field both have.
    then = _flat(launch["actor_config"])
    now = _flat(shipped.resolved_launch(name)["actor0"])
    assert {k: (then[k], now[k]) for k in set(then) & set(now) if then[k] != now[k]} == {}


def test_paper_is_the_command_that_made_curiosity_env1():
    meta = torch.load(ROOT / "results/policies/curiosity_env1.pt", weights_only=False)["meta"]
    trained = meta["trained"]  # what the file recorded of its run
    cfg = resolve("paper")
    assert (cfg.actor.env.world, cfg.actor.env.start, cfg.actor.env.reward) == (
        trained["world"],
        trained["start"],
        trained["reward"],
    )
    assert cfg.run.episodes == trained["episodes"] and cfg.run.actors == 2
    assert (cfg.learner.ddpg.hidden, cfg.learner.ddpg.layers) == (meta["hidden"], meta["layers"])
    # The run's recorded command line (the docs' experiment log, run 17 on
    # env1): the defaults plus these flags, no file.
    argv = "train --local --actors 2 --episodes 300 --world env1 --start fixed --reward curiosity"
    by_flags = resolve_train(build_parser("train").parse_args(argv.split()))
    strip = {"name", "description"}
    assert {k: v for k, v in as_dict(by_flags).items() if k not in strip} == {
        k: v for k, v in as_dict(cfg).items() if k not in strip
    }


def test_quickstart_is_what_the_main_command_runs():
    assert "--config quickstart" in (ROOT / "scripts/main.sh").read_text()
    cfg = resolve("quickstart")
    assert cfg.run.episodes == 6 and cfg.learner.replay.min_size == 200
    assert cfg.actor.env.world == "env1"  # from paper, which it extends


@pytest.mark.parametrize("name", NAMED)
def test_a_resolved_configuration_reads_back_from_its_toml(tmp_path, name):
    cfg = resolve(name, ["ddpg.hidden=64"])
    path = tmp_path / "config.toml"
    path.write_text(as_toml(cfg))
    again = resolve(path)
    assert as_dict(again) == as_dict(cfg) and again.learner.ddpg.hidden == 64
    assert read_toml(path)["name"] == name


def test_set_is_typed_and_names_what_exists():
    cfg = resolve("general-oracle", ["ddpg.hidden=64", "run.steps=500", "guide.kind=none"])
    assert (cfg.learner.ddpg.hidden, cfg.run.steps, cfg.actor.guide.kind) == (64, 500, "none")
    with pytest.raises(ConfigError, match="did you mean: learner.ddpg.hidden"):
        resolve("paper", ["ddpg.hiden=64"])
    with pytest.raises(ConfigError, match="expected int"):
        resolve("paper", ["ddpg.hidden=wide"])
    with pytest.raises(ConfigError, match="ambiguous"):
        resolve("paper", ["seed=3"])  # run.seed, actor.seed, learner.seed, ...
    with pytest.raises(ConfigError, match="invalid choice 'boredom'"):
        resolve("paper", ["reward=boredom"])
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        resolve("paper", ["ddpg.hidden"])


def test_bad_configuration_files_are_refused_by_name(tmp_path):
    with pytest.raises(ConfigError, match="there are: .*general-oracle.*paper"):
        resolve("no-such-config")
    bad = tmp_path / "bad.toml"
    bad.write_text("[learner\n")
    with pytest.raises(ConfigError, match="bad.toml: not valid TOML"):
        resolve(bad)
    bad.write_text("[learner]\nwidth = 3\n")
    with pytest.raises(ConfigError, match="learner: unknown keys \\['width'\\]"):
        resolve(bad)
    loop = tmp_path / "loop.toml"
    loop.write_text('extends = "loop"\n')
    with pytest.raises(ConfigError, match="extends itself"):
        resolve(loop)


def test_a_role_started_on_its_own_takes_the_same_config():
    actor, _ = parse_role("actor", ["--config", "general-oracle", "--id", "a7", "--seed", "9"])
    assert (actor.env.reward, actor.env.frontier_clearance, actor.slam) == ("oracle", 0.25, "truth")
    assert (actor.actor_id, actor.seed) == ("a7", 9)  # its own flags win over the file
    learner, _ = parse_role("learner", ["--config", "general-oracle", "--set", "ddpg.hidden=32"])
    assert (learner.ddpg.hidden, learner.policy_every) == (32, 10000)


def test_flags_of_train_replace_the_files_budget():
    args = build_parser("train").parse_args(
        ["train", "--local", "--config", "general-oracle", "--episodes", "4"]
    )
    cfg = resolve_train(args)
    assert (cfg.run.episodes, cfg.run.steps) == (4, 0)
    cfg.run.check_budget()


@pytest.mark.parametrize("budget", [["--episodes", "1"], ["--steps", "1"]])
def test_a_budget_smaller_than_the_actors_is_refused(budget):
    """Shared over two actors, one episode left the second a share of 0,
    which read as no limit: that run never stopped."""
    args = build_parser("train").parse_args(
        ["train", "--local", "--config", "general-oracle", *budget]
    )
    cfg = resolve_train(args)
    with pytest.raises(ConfigError, match="fewer than the 2 actors"):
        cfg.run.check_budget()
    one = build_parser("train").parse_args(
        ["train", "--local", "--config", "general-oracle", *budget, "--actors", "1"]
    )
    resolve_train(one).run.check_budget()


def test_every_file_a_run_writes_carries_its_configuration(tmp_path):
    sets = [
        "run.steps=120",
        f"run.out={tmp_path}",
        "run.quiet=true",
        "actor.slam=truth",
        "actor.env.max_actions=30",
        "learner.ddpg.hidden=32",
        "learner.replay.min_size=40",
        "learner.publish_every=5",
        "learner.policy_every=20",
        "learner.tensorboard=false",
    ]
    result = train_serial(resolve("paper", sets))
    assert read_toml(tmp_path / "config.toml")["learner"]["ddpg"]["hidden"] == 32
    launch = json.loads((tmp_path / "launches.jsonl").read_text().splitlines()[-1])
    assert launch["config"]["name"] == "paper"
    policies = sorted((tmp_path / "policies").glob("policy_*.pt"))
    assert policies, "policy_every wrote no policy file"
    for path in (Path(result["checkpoint"]), policies[-1]):
        info = card(path)
        assert info["config_name"] == "paper" and info["reward"] == "curiosity"
        assert info["network"]["hidden"] == 32 and info["seed"] == 0
        assert info["code_version"] and info["lacks"] == []
        assert info["config"]["learner"]["out"] == str(tmp_path)


def test_the_shipped_files_carry_the_configuration_that_made_them():
    for file, (name, _, commit) in shipped.SHIPPED.items():
        info = card(ROOT / "results" / "policies" / file)
        assert info["config_name"] == name and info["code_version"] == commit
        assert info["lacks"] == []


def test_policy_info_reads_the_shipped_explorer_file():
    """``policy info`` on the learned explorer: its configuration, rule, model
    and training, from the file alone (it used to fail on the Actor's keys)."""
    path = ROOT / "results" / "policies" / "explorer.pt"
    info = card(path)
    assert (info["kind"], info["config_name"], info["lacks"]) == ("explorer", "explorer-rbpf", [])
    assert info["rule"]["tour"] == 8 and info["chooser"]["merge"] == 2
    assert info["model"]["crops"] == [32, 3, 34] and info["training"]["flats"] == 300
    assert info["seed"] == info["config"]["run"]["seed"] == 2
    assert info["config"]["data"]["poses"] == "rbpf"
    assert info["validation"]["vs_info_gain"]["ratio"] < 1
    proc = subprocess.run(
        [sys.executable, "-m", "curiosity_mapper", "policy", "info", str(path)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "explorer-rbpf" in proc.stdout and "x info-gain" in proc.stdout


def test_a_file_from_before_configurations_says_what_it_lacks(tmp_path):
    blob = torch.load(ROOT / "results/policies/oracle_general.pt", weights_only=False)
    for key in ("config", "code_version", "stamped_from"):
        blob["meta"].pop(key)
    old = tmp_path / "old.pt"
    torch.save(blob, old)
    info = card(old)
    assert {"config", "code_version", "reward", "noise", "guide", "seed"} <= set(info["lacks"])
    assert info["network"]["hidden"] == 256  # what it does carry is still read


def test_actor_help_lists_what_people_change_and_says_where_the_rest_is():
    parser = build_parser("actor")
    actor = next(a for a in parser._subparsers._group_actions[0].choices.values() if a.epilog)
    options = [a for a in actor._actions if a.option_strings and a.dest != "help"]
    assert len(options) <= 45
    assert "env.rewards.*" in actor.epilog and "--set" in actor.epilog
    # a setting without a flag is still one --set away
    cfg, _ = parse_role("actor", ["--set", "rewards.alpha=2.5", "--set", "sim.robot.radius=0.2"])
    assert (cfg.env.rewards.alpha, cfg.env.sim.robot.radius) == (2.5, 0.2)


@pytest.mark.integration
def test_train_config_general_oracle_starts_that_run(tmp_path):
    """The shipped file's configuration, end to end over Zenoh, on a small
    budget: every role starts from the run folder's config.toml."""
    from curiosity_mapper.cli.base import cli_argv

    out = tmp_path / "run"
    small = ["learner.ddpg.hidden=32", "learner.replay.min_size=64", "learner.tensorboard=false"]
    argv = cli_argv(
        "train", "--local", "--config", "general-oracle", "--steps", "200", "--out", str(out),
        "--quiet", "--json", *[f"--set={s}" for s in small],
    )  # fmt: skip
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    assert doc["env_steps"] == 200 and doc["observation_spec"]["map_crop"] == 15
    launch = json.loads((out / "launches.jsonl").read_text().splitlines()[0])
    config_file = str(out / "config.toml")
    assert all(config_file in argv for name, argv in launch["argv"].items() if name != "router")
    info = card(Path(doc["checkpoint"]))
    assert (info["config_name"], info["reward"], info["network"]["hidden"]) == (
        "general-oracle",
        "oracle",
        32,
    )


def test_a_past_runs_launch_becomes_a_configuration_that_reruns_it():
    launch = json.loads(
        (ROOT / "results/general/run21/s0/launches.jsonl").read_text().split("\n")[0]
    )
    from tests.script_module import load_script

    cfg = load_script("launch_to_config").config_of(launch, "run21-s0")
    differs = {
        k
        for k, v in _flat(as_dict(cfg)).items()
        if v != _flat(as_dict(resolve("general-oracle")))[k]
    }
    assert differs == {"name", "description", "run.out", "learner.out", "slam.threads"}
    twin = json.loads((ROOT / "results/general/run16/s0/launches.jsonl").read_text().split("\n")[0])
    with pytest.raises(SystemExit, match="twin-critics.*removed"):
        load_script("launch_to_config").config_of(twin, "run16")


def test_a_help_group_is_titled_by_a_docstring_or_the_class_name():
    """A dataclass without a docstring has its signature as ``__doc__``:
    ``monitor --help`` showed it as a group title."""
    import argparse
    import dataclasses

    from curiosity_mapper.common.config import add_arguments, param

    @dataclasses.dataclass
    class Plain:
        wait: float = param(5.0, "seconds")

    parser = argparse.ArgumentParser()
    add_arguments(parser, Plain)
    assert "Plain:" in parser.format_help() and "wait: 'float'" not in parser.format_help()
    for command in ("monitor", "compare", "evaluate", "train", "bench"):
        text = build_parser(command).format_help()
        assert ": '" not in text, command  # no "name: 'type' = default" signature
