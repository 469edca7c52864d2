"""Model selection on validation flats: the curve, the selected snapshot,
and the refusal to select on test worlds."""

import json

import numpy as np
import pytest

from curiosity_mapper.bench.learner import _fill
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.policy import load_policy
from curiosity_mapper.common.spec import EnvironmentSpec
from curiosity_mapper.learner.config import DDPGConfig, ReplayConfig
from curiosity_mapper.learner.learner import Learner, LearnerConfig
from curiosity_mapper.validate import validate


@pytest.fixture
def run_with_snapshots(tmp_path):
    cfg = LearnerConfig(
        out=str(tmp_path),
        tensorboard=False,
        policy_every=3,
        ddpg=DDPGConfig(hidden=16, batch_size=8),
        replay=ReplayConfig(min_size=50, samples_per_insert=0.0, persist=False),
    )
    learner = Learner(cfg, EnvironmentSpec(80))
    _fill(learner, 200, np.random.default_rng(0))
    for _ in range(6):
        learner.train_step()
    learner.close()
    return tmp_path


def test_snapshots_are_actor_only_policy_files_with_their_updates(run_with_snapshots):
    files = sorted((run_with_snapshots / "policies").glob("*.pt"))
    assert [f.name for f in files] == ["policy_00000003.pt", "policy_00000006.pt"]
    actor, meta = load_policy(files[1])
    assert meta["updates"] == 6 and meta["obs_dim"] == 87 and actor.body[0].out_features == 16


def test_validate_scores_every_snapshot_once_and_copies_the_best(run_with_snapshots):
    logs = []
    doc = validate(run_with_snapshots, "flat:validation:2", log=logs.append)
    assert [e["updates"] for e in doc["snapshots"]] == [3, 6]
    assert doc["worlds"] == ["flat:100", "flat:101"] and doc["poses"] == "truth"
    best = max(
        doc["snapshots"],
        key=lambda e: (e["completeness_mean"] - 0.5 * e["crash_rate"], e["updates"]),
    )
    assert doc["selected"] == best["policy"]
    for e in doc["snapshots"]:  # each run kept, its figures those of the mean
        rows = e["per_run"]
        assert [r["world"] for r in rows] == ["flat:100", "flat:101"]
        assert np.mean([r["completeness"] for r in rows]) == pytest.approx(
            e["completeness_mean"], abs=1e-4
        )
        assert sum(r["crashed"] for r in rows) == e["crashes"]
        ends = [r["actions"] >= 500 and not r["crashed"] for r in rows]
        assert e["at_limit"] == sum(ends)
    assert (run_with_snapshots / "selected.pt").read_bytes() == (
        run_with_snapshots / "policies" / best["policy"]
    ).read_bytes()
    assert (run_with_snapshots / "validation.png").stat().st_size > 1000
    on_disk = json.loads((run_with_snapshots / "validation.json").read_text())
    assert on_disk["selected"] == doc["selected"]
    logs.clear()
    validate(run_with_snapshots, "flat:validation:2", log=logs.append)  # nothing new
    assert not any(m.startswith(("[validate] 1/", "[validate] 2/")) for m in logs)


@pytest.mark.parametrize(
    "world",
    [
        "env2",
        "flat:validation:1,env3",
        "flat:7",
        "flat:test:3",
        "flat:final:1",
        "flat:550",
        "flat:300",
    ],
)
def test_selection_on_a_test_world_is_refused(run_with_snapshots, world):
    with pytest.raises(ConfigError, match="test world"):
        validate(run_with_snapshots, world)


def test_a_run_without_snapshots_says_how_to_get_them(tmp_path):
    with pytest.raises(ConfigError, match="learner.policy_every"):
        validate(tmp_path)
