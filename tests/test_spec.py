"""The observation spec, defined once: the env gives it, the actors send it,
the learner adopts or refuses it, policy files and the server carry it."""

import numpy as np
import pytest

from curiosity_mapper.actors.env import ApartmentExploreEnv
from curiosity_mapper.actors.sender import BatchBuilder
from curiosity_mapper.common.codec import decode, encode
from curiosity_mapper.common.errors import SpecMismatch
from curiosity_mapper.common.policy import load_policy
from curiosity_mapper.common.spec import EnvironmentSpec
from curiosity_mapper.learner.config import DDPGConfig, ReplayConfig
from curiosity_mapper.learner.learner import Learner, LearnerConfig
from curiosity_mapper.policy_server import PolicyServer

PAPER = EnvironmentSpec(80)
SECTORS = EnvironmentSpec(80, frontier_sectors=8)


def learner(tmp_path, **kw) -> Learner:
    cfg = LearnerConfig(
        out=str(tmp_path),
        tensorboard=False,
        ddpg=DDPGConfig(hidden=16),
        replay=ReplayConfig(capacity=1000),
        **kw,
    )
    return Learner(cfg)


@pytest.mark.parametrize("sectors", [0, 8])
def test_the_spec_is_the_envs_observation(sectors):
    env = ApartmentExploreEnv(frontier_sectors=sectors)
    spec = env.environment_spec
    obs, _ = env.reset(seed=0)
    assert spec == EnvironmentSpec(80, frontier_sectors=sectors)
    assert obs.shape == (spec.obs_dim,)
    assert env.observation_space.shape == (spec.obs_dim,) and spec.scale().shape == obs.shape
    layout = spec.layout()
    assert sum(s["size"] for s in layout) == spec.obs_dim
    assert [s["name"] for s in layout][-1] == (
        "frontier_sectors" if sectors else "actions_left_fraction"
    )
    assert EnvironmentSpec.from_dict(spec.to_dict()) == spec


def test_a_learner_adopts_the_first_actors_spec_and_refuses_another(tmp_path):
    lr = learner(tmp_path)
    assert not lr.ready
    ok, reply = lr.weights_reply(encode("weights.query"))
    assert not ok and "no observation spec yet" in decode(reply)["reason"]
    ok, reply = lr.weights_reply(encode("weights.query", obs_spec=SECTORS.to_dict()))
    assert ok and decode(reply, expect="weights")["obs_spec"] == SECTORS.to_dict()
    assert lr.ready and lr.obs_dim == 95
    ok, reply = lr.weights_reply(encode("weights.query", obs_spec=PAPER.to_dict()))
    reason = decode(reply)["reason"]
    assert not ok and "takes observations of 95 values" in reason and "gives 87 values" in reason
    with pytest.raises(SpecMismatch):
        lr.adopt(PAPER, "actor x")


def test_a_batch_of_another_spec_never_reaches_the_replay(tmp_path):
    lr = learner(tmp_path, beams=80)  # the spec given on the command line
    assert lr.ready and lr.spec == PAPER
    batch = BatchBuilder("a0", SECTORS.obs_dim, 2, spec=SECTORS.to_dict())
    for _ in range(2):
        obs = np.zeros(SECTORS.obs_dim, np.float32)
        batch.add(obs, np.zeros(2), 0.0, obs, False, 0, False)
    msg, error = lr.parse_ingest(batch.seal()[1])
    ok, reply = lr.ingest.serve(msg)
    assert not ok and "actor a0's env gives 95 values" in decode(reply)["reason"]
    assert lr.replay.inserted == 0


def test_a_resumed_learner_keeps_its_checkpoints_spec(tmp_path):
    first = learner(tmp_path)
    first.adopt(SECTORS, "actor a0")
    first.checkpoint()
    first.close()
    again = learner(tmp_path, resume=True)
    assert again.spec == SECTORS
    with pytest.raises(SpecMismatch, match="the checkpoint"):
        learner(tmp_path, resume=True, beams=80)


def test_policy_files_carry_the_spec_and_old_ones_get_theirs():
    actor, meta = load_policy("results/policies/curiosity_env1.pt")  # written before the spec
    assert meta["spec"] == PAPER.to_dict()
    server = PolicyServer(actor, meta, 1, "test", max_batch=4)
    info = server.info()
    assert info["observation_size"] == 87 and info["observation_spec"] == PAPER.to_dict()
    assert info["observation_layout"] == PAPER.layout()


def test_a_bad_spec_is_refused_with_a_reason():
    for bad in ({"beams": 0}, {"novelty_sectors": 3}, "eighty", None):
        with pytest.raises(SpecMismatch, match="spec"):
            EnvironmentSpec.from_dict(bad)
    # novelty sectors: an option since removed; every file so far says 0 and loads
    assert EnvironmentSpec.from_dict({"beams": 80, "novelty_sectors": 0}) == PAPER
    for old in ({"spec": {"beams": 80, "novelty_sectors": 8}}, {"novelty_sectors": 8, "beams": 80}):
        with pytest.raises(SpecMismatch, match="8 novelty sectors.*no longer"):
            EnvironmentSpec.from_meta({**old, "obs_dim": 95})


def test_evaluate_takes_the_shipped_general_explorer_and_builds_its_observation():
    """The file says its layout; evaluate builds that env (sectors and field on)
    without being told, RBPF in the loop."""
    from curiosity_mapper.actors.env import EnvConfig
    from curiosity_mapper.evaluate import evaluate

    result = evaluate(
        "results/policies/curiosity_general.pt",
        ["env3"],
        1,
        1,
        None,
        EnvConfig(max_actions=8),
        log=lambda _m: None,
    )
    (run,) = result["runs"]
    assert run["actions"] == 8 and not run["crashed"] and 0.0 < run["completeness"] < 1.0
    assert result["poses"] == "rbpf"
    # The observation's features (frontier map, sectors, field) are timed
    # apart from the policy call; the paper's 87 values alone cost nothing there.
    assert run["features_ms"] > 0 and result["features_ms_mean"] == run["features_ms"]
    plain = evaluate("random", ["env3"], 1, 1, None, EnvConfig(max_actions=8), log=lambda _m: None)
    assert plain["runs"][0]["features_ms"] == 0.0 or plain["runs"][0]["features_ms"] < 0.01
