"""The shipped learned explorer: it loads, carries the configuration it was
trained from, and drives a whole episode under the RBPF without a crash."""

from __future__ import annotations

from pathlib import Path

from curiosity_mapper.common.config import to_dict

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / "results" / "policies" / "explorer.pt"
SHIPPED_CONFIG = "explorer-rbpf"  # configs/explorer/explorer-rbpf.toml


def test_the_shipped_explorer_carries_its_configuration():
    from curiosity_mapper.actors.explorer import is_explorer_file, load_explorer
    from curiosity_mapper.explorer_train import resolve

    assert is_explorer_file(SHIPPED)
    rule, meta = load_explorer(SHIPPED)
    assert meta["config"] == SHIPPED_CONFIG and rule.net is not None
    cfg, _ = resolve(SHIPPED_CONFIG, [f"run.seed={meta['train_config']['run']['seed']}"])
    shipped, named = meta["train_config"], to_dict(cfg)
    for section in ("data", "model", "rule", "chooser"):  # what decides it, not where it went
        assert shipped[section] == named[section], section
    assert meta["rule"] == {
        "decay": cfg.rule.decay,
        "threshold": cfg.rule.threshold,
        "tour": cfg.rule.tour,
        "keep_m": cfg.rule.keep_m,
        "tiny": cfg.data.tiny,
    }
    assert (rule.tour, rule.threshold) == (cfg.rule.tour, cfg.rule.threshold)
    assert meta["chooser"]["merge"] == cfg.data.merge  # the grid the model's crops were cut on
    assert meta["chooser"]["sweep"] == cfg.chooser.sweep  # its endgame
    assert meta["validation"]["worlds"].startswith("flat:validation")


def test_the_shipped_explorer_maps_a_flat_under_the_rbpf_without_a_crash():
    from curiosity_mapper.actors.env import EnvConfig
    from curiosity_mapper.actors.explorer import explorer_policy
    from curiosity_mapper.wiring import make_env

    env = make_env(EnvConfig(world="flat:1000", pose_source="rbpf", completeness_goal=0.95))
    policy = explorer_policy(SHIPPED, env)
    obs, info = env.reset(seed=0, options={"start": 0})
    policy.reset()
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
    env.close()
    assert not info["crashed"] and info["completeness"] >= 0.95, info
    assert policy.scorer.net is not None and policy.monitor is not None
