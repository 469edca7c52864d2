import threading
import time

import numpy as np
import pytest
import torch

from curiosity_mapper.common.policy import Actor, load_policy, save_policy
from curiosity_mapper.common.spec import EnvironmentSpec
from curiosity_mapper.learner.checkpoint import latest_checkpoint, load_latest, save_checkpoint
from curiosity_mapper.learner.config import DDPGConfig
from curiosity_mapper.learner.ddpg import DDPG, Batch
from curiosity_mapper.learner.networks import Critic
from curiosity_mapper.learner.replay import RateLimiter, ReplayBuffer

OBS = 87


def small():
    return DDPGConfig(hidden=32, layers=3, batch_size=16)


def test_networks_follow_the_paper():
    scale = EnvironmentSpec(80).scale()
    actor = Actor(OBS, 512, 3, scale)
    linears = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)]
    assert [m.out_features for m in linears] == [512, 512, 512, 2]
    out = actor(torch.randn(5, OBS) * 5)
    assert out.shape == (5, 2)
    assert (out[:, 0] >= 0).all() and (out[:, 0] <= 1).all() and out[:, 1].abs().max() <= 1
    critic = Critic(OBS, 512, 3, scale)
    assert critic.first.in_features == OBS and critic.second.in_features == 512 + 2
    assert critic(torch.randn(5, OBS), out).shape == (5,)


def test_ddpg_learns_a_one_step_problem():
    """Reward = -(a0 - 0.8)^2 - a1^2, terminal: the actor must find (0.8, 0)."""
    torch.manual_seed(0)
    agent = DDPG(
        DDPGConfig(hidden=64, layers=3, batch_size=64, actor_lr=1e-4, critic_lr=1e-3),
        OBS,
        np.ones(OBS, np.float32),
    )
    rng = np.random.default_rng(0)
    for _ in range(1500):
        obs = torch.from_numpy(rng.normal(scale=0.1, size=(64, OBS)).astype(np.float32))
        act = torch.from_numpy(
            np.stack([rng.random(64), rng.uniform(-1, 1, 64)], 1).astype(np.float32)
        )
        rew = -((act[:, 0] - 0.8) ** 2) - act[:, 1] ** 2
        agent.update(Batch(obs, act, rew, obs, torch.ones(64)))
    a = agent.actor(torch.from_numpy(rng.normal(scale=0.1, size=(32, OBS)).astype(np.float32)))
    a = a.detach()
    assert abs(float(a[:, 0].mean()) - 0.8) < 0.1 and float(a[:, 1].abs().mean()) < 0.15


def test_soft_update_moves_targets_by_tau():
    agent = DDPG(small(), OBS, np.ones(OBS, np.float32))
    before = [p.clone() for p in agent.actor_target.parameters()]
    b = Batch(
        torch.randn(16, OBS),
        torch.rand(16, 2),
        torch.randn(16),
        torch.randn(16, OBS),
        torch.zeros(16),
    )
    agent.update(b)
    for t0, t1, p in zip(
        before, agent.actor_target.parameters(), agent.actor.parameters(), strict=True
    ):
        np.testing.assert_allclose(t1.detach(), t0 + 0.005 * (p.detach() - t0), atol=1e-6)


def test_replay_ring_and_thread_safety():
    buf = ReplayBuffer(100, OBS)
    for i in range(3):
        n = 40
        obs = np.full((n, OBS), i, np.float32)
        buf.add_batch(obs, np.zeros((n, 2)), np.full(n, i), obs, np.zeros(n))
    assert buf.size == 100 and buf.inserted == 120
    assert set(np.unique(buf.reward)) == {0.0, 1.0, 2.0}
    assert (buf.reward[:20] == 2).all()  # the oldest 20 were overwritten
    stop = threading.Event()

    def writer():
        while not stop.is_set():
            obs = np.ones((10, OBS), np.float32)
            buf.add_batch(obs, np.zeros((10, 2)), np.ones(10), obs, np.zeros(10))

    t = threading.Thread(target=writer)
    t.start()
    for _ in range(200):
        b = buf.sample(32)
        assert b.obs.shape == (32, OBS) and torch.isfinite(b.obs).all()
    stop.set()
    t.join()


def test_rate_limiter_bounds_samples_per_insert_and_never_blocks_forever():
    lim = RateLimiter(samples_per_insert=4.0, min_size=10, tolerance=8)
    assert not lim.can_sample(5, 4)  # below min size
    assert lim.can_sample(10, 4)
    inserted = 20
    granted = 0
    while lim.can_sample(inserted, 4):
        lim.sampled(4)
        granted += 1
    assert lim.samples <= 4.0 * (inserted - 10) + 8
    assert granted == (4 * 10 + 8) // 4
    assert lim.wait(lambda: inserted, 4, timeout=0.05) is False  # actors gone: returns
    assert lim.wait(lambda: inserted + 100, 4, timeout=0.05) is True
    free = RateLimiter(0.0, 1, 0)
    assert free.can_sample(1, 1000)


def test_rate_limiter_holds_inserts_that_lead_too_far():
    lim = RateLimiter(samples_per_insert=64.0, min_size=100, tolerance=0, max_lead=50)
    stop = threading.Event()
    assert lim.insert_allowed(90)  # below min size: always
    assert lim.insert_allowed(150) and not lim.insert_allowed(151)
    lim.sampled(64 * 10)  # the learner caught up by 10 transitions' worth
    assert lim.insert_allowed(160)
    assert lim.wait_insert(lambda: 500, timeout=0.05, stop=stop) is False  # bounded wait
    stop.set()
    t0 = time.monotonic()
    assert lim.wait_insert(lambda: 500, timeout=30, stop=stop) is False  # a stop ends it
    assert time.monotonic() - t0 < 1


def test_checkpoints_are_atomic_rotated_and_resumable(tmp_path):
    agent = DDPG(small(), OBS, np.ones(OBS, np.float32))
    for k in range(1, 6):
        save_checkpoint(tmp_path, k * 100, {"ddpg": agent.state_dict(), "k": k}, {"a": 1}, keep=3)
    names = sorted(p.name for p in (tmp_path / "checkpoints").glob("ckpt_*.pt"))
    assert names == ["ckpt_0000000300.pt", "ckpt_0000000400.pt", "ckpt_0000000500.pt"]
    assert (tmp_path / "checkpoints" / "config.json").is_file()
    assert not list((tmp_path / "checkpoints").glob("*.tmp"))
    # a torn newest file is skipped in favour of the previous one
    (tmp_path / "checkpoints" / "ckpt_0000000600.pt").write_bytes(b"torn")
    state, path = load_latest(tmp_path)
    assert state["k"] == 5 and path.name == "ckpt_0000000500.pt"
    assert latest_checkpoint(tmp_path).name == "ckpt_0000000600.pt"
    other = DDPG(small(), OBS, np.ones(OBS, np.float32), seed=1)
    other.load_state_dict(state["ddpg"])
    for a, b in zip(agent.actor.parameters(), other.actor.parameters(), strict=True):
        assert torch.equal(a, b)


def test_policy_file_round_trip(tmp_path):
    scale = EnvironmentSpec(80).scale()
    actor = Actor(OBS, 32, 3, scale)
    meta = {"obs_dim": OBS, "hidden": 32, "layers": 3, "obs_scale": scale.tolist()}
    save_policy(tmp_path / "p.pt", actor, meta)
    back, m = load_policy(tmp_path / "p.pt")
    x = torch.randn(4, OBS)
    assert torch.equal(actor(x), back(x)) and m["hidden"] == 32
    (tmp_path / "bad.pt").write_bytes(b"nope")
    with pytest.raises(ValueError):
        load_policy(tmp_path / "bad.pt")
    with pytest.raises(FileNotFoundError):
        load_policy(tmp_path / "missing.pt")


def test_preactivation_penalty_keeps_the_heads_out_of_saturation():
    """A critic that always wants more of both outputs pushes a plain DDPG actor
    into saturation; the penalty holds the pre-activations at a finite level."""
    rng = np.random.default_rng(0)
    results = {}
    for penalty in (0.0, 1e-2):
        torch.manual_seed(0)
        agent = DDPG(
            DDPGConfig(
                hidden=32, layers=3, batch_size=32, actor_lr=1e-3, preactivation_penalty=penalty
            ),
            OBS,
            np.ones(OBS, np.float32),
        )
        for _ in range(600):
            obs = torch.from_numpy(rng.normal(scale=0.1, size=(32, OBS)).astype(np.float32))
            act = torch.from_numpy(
                np.stack([rng.random(32), rng.uniform(-1, 1, 32)], 1).astype(np.float32)
            )
            rew = 10 * (act[:, 0] - act[:, 1])  # more speed and more right turn, always
            agent.update(Batch(obs, act, rew, obs, torch.ones(32)))
        z = agent.actor.pre_activation(torch.zeros(8, OBS)).detach().abs().mean()
        results[penalty] = float(z)
    assert results[0.0] > 8  # saturated: sigmoid'(8) ~ 3e-4
    assert results[1e-2] < 0.6 * results[0.0]


def test_metrics_csv_keeps_every_name(tmp_path):
    import csv

    from curiosity_mapper.learner.metrics import Metrics

    m = Metrics(tmp_path, tensorboard=False)
    m.scalars(0, {"perf/updates_per_s": 0.0})
    m.scalars(10, {"perf/updates_per_s": 5.0, "losses/critic": 1.5})
    m.close()
    with open(tmp_path / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["name"] for r in rows} == {"perf/updates_per_s", "losses/critic"}
    assert [r["value"] for r in rows if r["name"] == "losses/critic"] == ["1.5"]


def _four_transitions(ingest, actor, seq):
    """A parsed batch of four zero transitions from ``actor`` (incarnation = id)."""
    from curiosity_mapper.common.codec import encode

    obs = np.zeros((4, 87), np.float32)
    payload = encode(
        "transitions",
        actor=actor,
        incarnation=actor,
        seq=seq,
        policy_version=0,
        obs=obs,
        action=np.zeros((4, 2)),
        reward=np.zeros(4),
        next_obs=obs,
        terminated=np.zeros(4),
    )
    return ingest.parse(payload)[0]


def test_held_acks_never_block_the_others():
    """The rate limiter holds one actor's batches (in order); a leaving actor's
    flush and a resend go through at once; held ones go after max_delay."""
    from types import SimpleNamespace

    from curiosity_mapper.common.codec import decode, encode
    from curiosity_mapper.learner.ingest import Ingest
    from curiosity_mapper.learner.service import HeldAcks

    replay = ReplayBuffer(10_000, 87)
    learner = SimpleNamespace(
        replay=replay, ingest=Ingest(replay, 87), limiter=RateLimiter(64.0, 0, 0, max_lead=1)
    )
    held = HeldAcks(learner, max_delay=0.3)

    def batch(actor, seq):
        return _four_transitions(learner.ingest, actor, seq)

    assert not held.offer("a0/0", batch("a0", 0))  # nothing leads yet: served now
    learner.ingest.serve(batch("a0", 0))
    assert held.offer("a0/1", batch("a0", 1)) and held.offer("a0/2", batch("a0", 2))
    assert not held.offer("a0/0 again", batch("a0", 0))  # a resend is only acked again
    learner.ingest.serve(batch("b1", 0))
    learner.ingest.serve(learner.ingest.parse(encode("leaving", actor="b1", incarnation="b1"))[0])
    assert not held.offer("b1/1", batch("b1", 1))  # the leaving actor is not paced
    assert held.release() == []  # a0 still leads, its batches wait
    time.sleep(0.35)
    released = held.release()
    assert [q for q, _, _ in released] == ["a0/1", "a0/2"]  # after max_delay, in order
    assert all(ok and not decode(r)["duplicate"] for _, ok, r in released)
    assert not held and replay.inserted == 16


def test_a_resend_of_a_held_batch_replaces_its_query_and_is_inserted_once():
    """The actor's ack timeout can run out while its batch is held: the resend
    takes the held copy's place, its query gets the ack, nothing is a duplicate."""
    from types import SimpleNamespace

    from curiosity_mapper.common.codec import decode
    from curiosity_mapper.learner.ingest import Ingest
    from curiosity_mapper.learner.service import HeldAcks

    replay = ReplayBuffer(10_000, 87)
    learner = SimpleNamespace(
        replay=replay, ingest=Ingest(replay, 87), limiter=RateLimiter(64.0, 0, 0, max_lead=1)
    )
    held = HeldAcks(learner, max_delay=0.2)
    learner.ingest.serve(_four_transitions(learner.ingest, "a0", 0))
    assert held.offer("a0/1", _four_transitions(learner.ingest, "a0", 1))
    assert held.offer("a0/2", _four_transitions(learner.ingest, "a0", 2))
    assert held.offer("a0/1 again", _four_transitions(learner.ingest, "a0", 1))
    assert held.offer("a0/2 again", _four_transitions(learner.ingest, "a0", 2))
    assert len(held.items) == 2 and held.requeried == 2
    time.sleep(0.25)
    released = held.release()
    assert [q for q, _, _ in released] == ["a0/1 again", "a0/2 again"]
    assert all(ok and not decode(r)["duplicate"] for _, ok, r in released)
    ledger = learner.ingest.stats.actors["a0"]
    assert ledger.duplicates == 0 and replay.inserted == 12


def test_held_acks_wait_for_the_lead_while_the_learner_samples():
    """No cap on a wait while the learner makes progress: a fast actor stays
    paced at the learner's rate; once the learner stops sampling, the cap
    releases what it held."""
    from types import SimpleNamespace

    from curiosity_mapper.learner.ingest import Ingest
    from curiosity_mapper.learner.service import HeldAcks

    replay = ReplayBuffer(10_000, 87)
    limiter = RateLimiter(4.0, 0, 0, max_lead=8)
    learner = SimpleNamespace(replay=replay, ingest=Ingest(replay, 87), limiter=limiter)
    held = HeldAcks(learner, max_delay=0.2)

    def batch(seq):
        return _four_transitions(learner.ingest, "a0", seq)

    for seq in range(3):  # 12 in: the lead (12 - 0 / 4) is past 8
        learner.ingest.serve(batch(seq))
    assert held.offer("a0/3", batch(3))
    for _ in range(4):  # the learner samples a little, never enough
        time.sleep(0.1)
        limiter.sampled(2)
        assert held.release() == []  # the lead is 12 - 8 / 4 = 10 at most: > 8
    limiter.sampled(12)  # now the lead is 12 - 20 / 4 = 7 <= 8
    assert [q for q, _, _ in held.release()] == ["a0/3"]
    for seq in range(4, 7):
        learner.ingest.serve(batch(seq))
    assert held.offer("a0/7", batch(7))
    time.sleep(0.25)  # no sampling for max_delay: the learner stalled
    assert [q for q, _, _ in held.release()] == ["a0/7"]


def test_a_twin_critic_checkpoint_is_refused_with_the_reason():
    state = DDPG(small(), OBS, np.ones(OBS, np.float32)).state_dict()
    state["critic2"] = state["critic"]  # what the removed TD3 option wrote
    with pytest.raises(ValueError, match="twin critics"):
        DDPG(small(), OBS, np.ones(OBS, np.float32)).load_state_dict(state)


def _episode(k: int) -> dict:
    return {
        "actor": "a0",
        "episode": k,
        "completeness": 0.5,
        "actions": 10,
        "length_m": 1.0,
        "return": 1.0,
        "crashed": False,
        "policy_version": 0,
        "world": "env1",
        "start": 0,
        "env_steps": 10,
        "guided_actions": 0,
    }


def test_a_resumed_learner_keeps_the_episodes_its_checkpoint_learned_from(tmp_path):
    from curiosity_mapper.common.runs import read_episodes
    from curiosity_mapper.learner.config import ReplayConfig
    from curiosity_mapper.learner.learner import Learner, LearnerConfig

    def cfg(resume: bool) -> LearnerConfig:
        return LearnerConfig(
            out=str(tmp_path),
            tensorboard=False,
            resume=resume,
            ddpg=DDPGConfig(hidden=16),
            replay=ReplayConfig(capacity=1000),
        )

    first = Learner(cfg(False), EnvironmentSpec(80))
    for k in range(3):
        first.metrics.episode(0, _episode(k))
    first.checkpoint()
    for k in range(3, 5):  # logged after the checkpoint: a kill -9 loses what they taught
        first.metrics.episode(0, _episode(k))
    first.metrics.close()
    with pytest.raises(ValueError, match="holds a run already"):
        Learner(cfg(False))  # a fresh learner never mixes with the run on record
    again = Learner(cfg(True))
    assert len(again.metrics.episodes) == 3
    assert [r["episode"] for r in read_episodes(tmp_path / "episodes.csv")] == [0, 1, 2]
    assert [r["episode"] for r in read_episodes(tmp_path / "episodes.lost.csv")] == [3, 4]
    again.metrics.episode(0, _episode(5))
    again.metrics.close()
    assert [r["episode"] for r in read_episodes(tmp_path / "episodes.csv")] == [0, 1, 2, 5]
    from curiosity_mapper.learner.checkpoint import checkpoint_episodes

    assert checkpoint_episodes(tmp_path) == 3


def test_a_fresh_local_run_sets_an_old_one_aside(tmp_path):
    from curiosity_mapper.launch import Launcher
    from curiosity_mapper.run_config import resolve

    def LocalRun(out, episodes, resume=False):  # noqa: N802 (reads as the run it builds)
        return resolve(None, [f"run.out={out}", f"run.episodes={episodes}", f"run.resume={resume}"])

    (tmp_path / "episodes.csv").write_text("wall_s,episode\n1.0,0\n")
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "ckpt_0000000100.pt").write_bytes(b"old")
    Launcher(LocalRun(out=tmp_path, episodes=2, resume=True))  # --resume: it stays
    assert (tmp_path / "episodes.csv").is_file() and not (tmp_path / "previous").exists()
    Launcher(LocalRun(out=tmp_path, episodes=2))
    (moved,) = (tmp_path / "previous").iterdir()
    assert (moved / "episodes.csv").read_text().endswith("1.0,0\n")
    assert (moved / "checkpoints" / "ckpt_0000000100.pt").read_bytes() == b"old"
    assert not (tmp_path / "episodes.csv").exists() and (tmp_path / "logs").is_dir()
    Launcher(LocalRun(out=tmp_path, episodes=2))  # nothing of a run left: nothing moves
    assert len(list((tmp_path / "previous").iterdir())) == 1


def test_curves_are_drawn_beside_the_training_loop_at_most_once_a_minute(tmp_path):
    from curiosity_mapper.learner.config import ReplayConfig
    from curiosity_mapper.learner.learner import Learner, LearnerConfig

    learner = Learner(
        LearnerConfig(
            out=str(tmp_path),
            tensorboard=False,
            ddpg=DDPGConfig(hidden=16),
            replay=ReplayConfig(capacity=1000),
        ),
        EnvironmentSpec(80),
    )
    for k in range(3):
        learner.metrics.episode(0, _episode(k))
    picture = tmp_path / "curves.png"
    learner.write_curves()  # the cadence's call: a thread draws, the loop goes on
    drawing = learner._curves
    assert drawing is not None and drawing.name == "curves"
    learner.write_curves()  # within the minute: no second redraw
    assert learner._curves is drawing
    drawing.join(timeout=60)
    assert picture.is_file()
    picture.unlink()
    learner.write_curves(wait=True)  # the end of a run: drawn before it returns
    assert picture.is_file()
    learner.close()


def test_a_resumed_learner_never_reuses_a_published_version(tmp_path):
    """A kill between a checkpoint and the versions cut after it: the learner
    resumed from that checkpoint numbers its weights past every version that
    went out, so a version never names two sets of weights."""
    from curiosity_mapper.bench.learner import _fill
    from curiosity_mapper.learner.checkpoint import load_published
    from curiosity_mapper.learner.config import ReplayConfig
    from curiosity_mapper.learner.learner import Learner, LearnerConfig

    def cfg(resume: bool) -> LearnerConfig:
        return LearnerConfig(
            out=str(tmp_path),
            tensorboard=False,
            resume=resume,
            publish_every=2,
            checkpoint_every=10,
            ddpg=DDPGConfig(hidden=16),
            replay=ReplayConfig(capacity=1000, min_size=64, samples_per_insert=0.0),
        )

    first = Learner(cfg(False), EnvironmentSpec(80))
    _fill(first, 500, np.random.default_rng(0))
    published = []
    while first.ddpg.updates < 16:  # a checkpoint at 10 (version 4), versions 5-8 after it
        if first.train_step(wait=0.0):
            published.append(first.version)
            first.weights_payload()  # what an actor's weights query gets
    first.metrics.close()  # then kill -9: nothing after the checkpoint is saved
    assert published == [1, 2, 3, 4, 5, 6, 7, 8] and load_published(tmp_path) == 8
    assert load_latest(tmp_path)[0]["counters"]["version"] == 4

    again = Learner(cfg(True))
    assert again.ddpg.updates == 10 and again.version == 9  # past 8, not 4 again
    assert load_published(tmp_path) == 9  # a second kill now cannot hand out 9 twice
    again.metrics.close()
    third = Learner(cfg(True))  # killed again before a new version or checkpoint
    assert third.version == 10
    third.metrics.close()
