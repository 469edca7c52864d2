"""Every role in one process (``train --serial``) and the actor loop on the
in-process interfaces: no Zenoh, no subprocess, deterministic for a seed."""

import json
import queue
import subprocess
import threading

import numpy as np
import pytest
import torch

from curiosity_mapper.actors.actor import ActorConfig, ActorLoop, Telemetry
from curiosity_mapper.actors.env import ApartmentExploreEnv
from curiosity_mapper.actors.sender import QueueTransitionSink
from curiosity_mapper.actors.weights import NewestWeights
from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common.codec import decode
from curiosity_mapper.common.errors import ConfigError, SpecMismatch
from curiosity_mapper.common.policy import Actor, LocalPolicy
from curiosity_mapper.common.runs import read_episodes
from curiosity_mapper.common.world import WorldError
from curiosity_mapper.launch import actor_argv, sitting
from curiosity_mapper.run_config import TrainConfig, resolve
from curiosity_mapper.serial import SerialRun, train_serial

TINY = [
    "learner.ddpg.hidden=32",
    "learner.replay.min_size=40",
    "learner.publish_every=5",
    "learner.checkpoint_every=1000",
    "learner.tensorboard=false",
]
TRUTH = ["actor.slam=truth", "actor.env.max_actions=30", "actor.batch_size=16"]


def run_config(out, sets=(), **kw) -> TrainConfig:
    """A configuration from the defaults: ``sets`` as --set takes them, ``kw``
    as the run's fields (``world`` and ``start`` the env's)."""
    env = {"world", "start"}
    sets = [*sets, f"run.out={out}"]
    sets += [f"{'actor.env' if k in env else 'run'}.{k}={v}" for k, v in kw.items()]
    return resolve(None, sets)


def tiny_run(out, **kw) -> TrainConfig:
    return run_config(out, [*TINY, *TRUTH, "run.quiet=true"], actors=2, **kw)


def published(weights, version: int, seed: int, obs_dim: int = 87, says_spec: bool = True):
    torch.manual_seed(seed)
    actor = Actor(obs_dim, 16, 2, np.ones(obs_dim, np.float32))
    state = {k: v.numpy() for k, v in actor.state_dict().items()}
    spec = {"beams": 80, "frontier_sectors": obs_dim - 87} if says_spec else None
    weights.publish(version, 10 * version, state, spec)
    return actor


def test_the_actor_loop_runs_on_in_process_interfaces():
    cfg = ActorConfig(actor_id="a0", slam="truth", max_steps=50, batch_size=16, weights_timeout=1)
    cfg.env.max_actions = 20
    env = ApartmentExploreEnv(cfg.env)
    out: queue.Queue = queue.Queue()
    weights = NewestWeights(env.environment_spec)
    published(weights, 1, seed=0)
    spec = env.environment_spec.to_dict()
    loop = ActorLoop(cfg, env, LocalPolicy(), QueueTransitionSink("a0", 87, out, 16, spec), weights)
    loop.start()
    for _ in range(20):  # the first batch of 16 goes out with version 1
        assert loop.step()
    published(weights, 2, seed=1)  # a new version while the loop runs: swapped between steps
    while loop.step():
        pass
    report = loop.close()
    assert report["env_steps"] == 50 and report["weight_swaps"] == 1
    assert (
        report["episodes"] == 2
    )  # 20-action episodes: two whole ones, the third cut by the budget
    messages = [decode(out.get_nowait()) for _ in range(out.qsize())]
    assert messages[-1].kind == "leaving"
    batches = [m for m in messages if m.kind == "transitions"]
    assert [m["seq"] for m in batches] == list(range(len(batches)))
    assert sum(len(m["reward"]) for m in batches) == 50
    assert batches[0]["policy_version"] == 1 and batches[-1]["policy_version"] == 2
    assert all(m["spec"] == spec for m in batches)
    summaries = [e for m in batches for e in m["episodes"]]
    assert [e["episode"] for e in summaries] == [1, 2] and summaries[1]["env_steps"] == 40


def test_the_actor_loop_refuses_weights_for_another_observation():
    cfg = ActorConfig(actor_id="a0", slam="truth", max_steps=5, weights_timeout=0.2)
    env = ApartmentExploreEnv(cfg.env)
    weights = NewestWeights(env.environment_spec)
    published(weights, 1, seed=0, obs_dim=95)  # a network for 8 frontier sectors more
    loop = ActorLoop(cfg, env, LocalPolicy(), QueueTransitionSink("a0", 87, queue.Queue()), weights)
    with pytest.raises(SpecMismatch, match="95 values .* 8 frontier sectors"):
        loop.start()  # says why at once, instead of waiting out the weights timeout
    assert weights.rejected == 1
    anonymous = NewestWeights(env.environment_spec)  # weights that do not name their spec
    published(anonymous, 1, seed=0, obs_dim=95, says_spec=False)
    loop = ActorLoop(
        cfg, env, LocalPolicy(), QueueTransitionSink("a0", 87, queue.Queue()), anonymous
    )
    with pytest.raises(SpecMismatch, match="policy takes 95 observation values"):
        loop.start()


class _Statuses(Telemetry):
    def __init__(self) -> None:
        self.phases: list[str] = []

    def status(self, stats: dict) -> None:
        self.phases.append(stats["phase"])


def test_the_actor_says_it_waits_for_its_first_weights_and_then_acts():
    """While the first weights are awaited the status goes on, phase 'waiting';
    status_every 0 (a status every step) must not make that wait spin."""
    cfg = ActorConfig(actor_id="a0", slam="truth", max_steps=5, weights_timeout=30)
    cfg.status_every = 0.0
    env = ApartmentExploreEnv(cfg.env)
    weights = NewestWeights(env.environment_spec)
    told = _Statuses()
    sink = QueueTransitionSink("a0", 87, queue.Queue())
    loop = ActorLoop(cfg, env, LocalPolicy(), sink, weights, telemetry=told)
    late = threading.Timer(1.2, published, (weights, 1, 0))  # the learner's warm-up
    late.start()
    loop.start()
    late.join()
    assert 2 <= len(told.phases) <= 4 and set(told.phases) == {"waiting"}, told.phases
    assert loop.status()["phase"] == "acting" and loop.step()
    # a refusal during the wait does not leave the actor 'waiting'
    refused = NewestWeights(env.environment_spec)
    published(refused, 1, seed=0, obs_dim=95)
    loop = ActorLoop(cfg, env, LocalPolicy(), sink, refused, telemetry=_Statuses())
    with pytest.raises(SpecMismatch):
        loop.start()
    assert loop.status()["phase"] == "acting"


def _trace(out):
    rows = read_episodes(out)
    return [(r["actor"], r["completeness"], r["actions"], r["return"]) for r in rows]


def test_a_serial_run_trains_counts_everything_and_repeats_for_a_seed(tmp_path):
    first = train_serial(tiny_run(tmp_path / "a", steps=160, seed=3))
    assert first["env_steps"] == first["transitions_received"] == 160
    assert (
        first["per_actor_env_steps"]
        == first["per_actor_transitions"]
        == {
            "actor0": 80,
            "actor1": 80,
        }
    )
    assert first["learner_updates"] > 0 and first["policy_version"] > 0
    assert min(first["per_actor_policy_version"].values()) > 0  # weights reached both
    assert first["rejected"] == first["gaps"] == 0 and first["episodes"] >= 4
    assert first["observation_spec"] == {
        "beams": 80,
        "novelty_sectors": 0,
        "max_range": 10.0,
        "frontier_sectors": 0,
        "frontier_field": 0,
        "frontier_field_margin": 1,
        "map_crop": 0,
        "map_crop_cell": 0.1,
        "frontier_clearance": 0.0,
    }
    again = train_serial(tiny_run(tmp_path / "b", steps=160, seed=3))
    assert _trace(tmp_path / "a") == _trace(tmp_path / "b")
    assert again["learner_updates"] == first["learner_updates"]
    a, b = (
        torch.load(p, weights_only=False)["actor"]
        for p in (first["checkpoint"], again["checkpoint"])
    )
    assert all(torch.equal(a[k], b[k]) for k in a)  # the same weights, bit for bit
    other = train_serial(tiny_run(tmp_path / "c", steps=160, seed=4))
    assert _trace(tmp_path / "c") != _trace(tmp_path / "a")
    assert other["env_steps"] == 160


def test_a_serial_run_resumes_from_its_checkpoint(tmp_path):
    first = train_serial(tiny_run(tmp_path, episodes=4))
    assert first["actor_episodes"] == first["episodes"] == 4
    second = train_serial(tiny_run(tmp_path, episodes=2, resume=True))
    assert second["episodes"] == 6 and second["learner_updates"] > first["learner_updates"]
    with pytest.raises(ConfigError, match="run.out_of_band: no such key"):
        tiny_run(tmp_path, episodes=2, out_of_band=1)
    with pytest.raises(WorldError, match="unknown world 'nowhere'"):
        SerialRun(tiny_run(tmp_path, episodes=2, world="nowhere"))  # before the folder is touched
    assert not (tmp_path / "previous").exists() and len(read_episodes(tmp_path)) == 6


def test_a_resumed_run_draws_new_training_flats(tmp_path):
    # Each sitting's actors get seeds of their own: with the first sitting's
    # seeds a resumed run replays its flats, starts and noise in order.
    run = {"world": "flat:train", "start": "random"}
    train_serial(tiny_run(tmp_path, episodes=2, **run))
    train_serial(tiny_run(tmp_path, episodes=2, resume=True, **run))
    rows = read_episodes(tmp_path)
    first = {r["world"] for r in rows[:2]}
    second = {r["world"] for r in rows[2:]}
    assert len(rows) == 4 and len(first) == len(second) == 2 and not first & second
    again = run_config(tmp_path, actors=2, episodes=1, resume=True)
    assert sitting(again) == 2 and sitting(run_config(tmp_path, actors=2, episodes=1)) == 0
    seeds = [actor_argv(again, i, k)[3] for k in (0, 1) for i in (0, 1)]
    assert seeds == ["0", "1", "1000000", "1000001"]


@pytest.mark.integration
def test_train_serial_from_the_command_line_has_the_local_keys(tmp_path):
    proc = subprocess.run(
        cli_argv(
            "train",
            "--serial",
            "--steps",
            "60",
            "--out",
            str(tmp_path),
            "--json",
            "--quiet",
            *[f"--set={a}" for a in TINY + TRUTH],
        ),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    contract = {
        "episodes",
        "env_steps",
        "transitions_received",
        "per_actor_transitions",
        "learner_updates",
        "policy_version",
        "checkpoint",
        "pids",
    }
    assert contract <= set(doc) and set(doc["pids"]) >= {"learner", "slam", "actors"}
    assert doc["env_steps"] == doc["transitions_received"] == 60
    assert (tmp_path / "curves.png").is_file() or doc["episodes"] == 0
