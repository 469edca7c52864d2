"""The learned explorer's scorer and file: it starts as info-gain, it learns,
and evaluate, compare and the ROS 2 node load it like any policy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from curiosity_mapper.actors.explorer import (
    FEATURES,
    LinearScorer,
    SetScorer,
    explorer_digest,
    info_gain_weights,
    is_explorer_file,
    load_explorer,
    make_chooser,
    save_explorer,
)
from curiosity_mapper.actors.explorer.chooser import ChooserConfig
from curiosity_mapper.common.errors import PolicyFileError


def _sets(seed: int, count: int = 20):
    rng = np.random.default_rng(seed)
    return [rng.normal(size=(int(rng.integers(1, 12)), len(FEATURES))) for _ in range(count)]


def test_an_untrained_scorer_scores_exactly_as_its_prior():
    scorer = SetScorer(hidden=16)
    prior = LinearScorer(info_gain_weights(0.1))
    for phi in _sets(0):
        np.testing.assert_array_equal(scorer.rank(phi), prior(phi))
    assert scorer.rank(np.zeros((0, len(FEATURES)))).shape == (0,)


def test_the_residual_learns_a_choice_the_prior_does_not_make():
    torch.manual_seed(0)
    scorer = SetScorer(hidden=16)
    phi = torch.as_tensor(_sets(1, 1)[0], dtype=torch.float32)
    prior_best = int(torch.argmax(phi.double() @ scorer.prior))
    target = (prior_best + 1) % len(phi)
    opt = torch.optim.Adam(scorer.parameters(), lr=0.05)
    for _ in range(200):
        loss = torch.nn.functional.cross_entropy(scorer(phi)[None], torch.tensor([target]))
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert int(np.argmax(scorer.rank(phi.numpy().astype(np.float64)))) == target != prior_best


def test_the_file_round_trips_and_refuses_what_is_not_one(tmp_path):
    scorer = SetScorer(hidden=8)
    with torch.no_grad():
        scorer.head.bias.fill_(0.5)
    path = save_explorer(tmp_path / "e.pt", scorer, ChooserConfig(), {"trained": {"steps": 3}})
    assert is_explorer_file(path)
    loaded, meta = load_explorer(path)
    assert meta["kind"] == "explorer" and meta["trained"] == {"steps": 3}
    assert meta["features"] == list(FEATURES) and meta["chooser"]["replan_every"] == 5
    phi = _sets(2, 1)[0]
    np.testing.assert_allclose(loaded.rank(phi), scorer.rank(phi))
    # another version's features
    blob = torch.load(path, weights_only=False)
    blob["meta"]["features"] = ["log_gain"]
    torch.save(blob, tmp_path / "old.pt")
    with pytest.raises(PolicyFileError, match="trained on the features"):
        load_explorer(tmp_path / "old.pt")
    (tmp_path / "junk.pt").write_bytes(b"not torch")
    assert not is_explorer_file(tmp_path / "junk.pt")
    with pytest.raises(PolicyFileError, match="not a curiosity-mapper explorer"):
        load_explorer(tmp_path / "junk.pt")


def test_evaluate_compare_and_the_digest_take_an_explorer_file(tmp_path):
    from curiosity_mapper.actors.env import EnvConfig
    from curiosity_mapper.actors.planners import planner_config
    from curiosity_mapper.compare import resolve_policy
    from curiosity_mapper.evaluate import eval_config_for, is_actor_file, make_policy
    from curiosity_mapper.wiring import make_env

    ig = planner_config("info-gain")
    path = save_explorer(
        tmp_path / "explorer.pt",
        SetScorer(hidden=8),
        ChooserConfig(replan_every=ig.replan_every),
        {},
    )
    assert not is_actor_file(str(path)) and eval_config_for(str(path))[0].completeness_goal == 0.99
    ref = resolve_policy(str(path))
    assert (ref.kind, ref.label) == ("explorer", "explorer")
    env = make_env(EnvConfig(world="flat:1000", pose_source="truth"))
    actions = {}
    for kind in ("file", "chooser"):
        policy = (
            make_policy(str(path), env, 0)
            if kind == "file"
            else make_chooser(env, LinearScorer(info_gain_weights(ig.decay)))
        )
        obs, _ = env.reset(seed=0, options={"start": 0})
        policy.reset()
        taken = []
        for _ in range(50):
            taken.append(policy(obs))
            obs, *_ = env.step(taken[-1])
        actions[kind] = np.array(taken)
    env.close()
    np.testing.assert_array_equal(actions["file"], actions["chooser"])  # untrained: info-gain
    before = explorer_digest(path)
    save_explorer(path, SetScorer(hidden=8), ChooserConfig(replan_every=1), {})
    assert explorer_digest(path) != before  # another file: its cached results do not apply
