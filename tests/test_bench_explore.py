"""``bench explore``: each policy's step times come from a whole real
episode, and the JSON carries what the contract names."""

import json
import subprocess

import pytest

from curiosity_mapper.bench.explore import bench_explore
from curiosity_mapper.cli.base import cli_argv, text_lines


def test_a_whole_episode_is_timed_for_every_policy_and_world():
    out = bench_explore(["info-gain", "nearest"], ["env1"], poses="truth")
    assert [r["policy"] for r in out["runs"]] == ["info-gain", "nearest"]
    for row in out["runs"]:
        assert row["steps"] > 20 and 0 < row["mean_ms"] <= row["p99_ms"] <= row["max_ms"]
        assert row["completeness"] > 0.5 and not row["crashed"]
    assert set(out["policies"]) == {"info-gain", "nearest"} and set(out["ratio"]) == {"nearest"}
    mean = out["policies"]["info-gain"]["mean_ms"]
    assert out["ratio"]["nearest"] == round(mean / out["policies"]["nearest"]["mean_ms"], 3)
    # without --json: one readable line per run and per figure, no dict reprs
    lines = text_lines(out)
    assert not any("{" in line for line in lines), lines
    assert lines[1].split()[:3] == ["runs[0]", "policy=info-gain", "world=env1"]
    assert any(line.split() == ["ratio.nearest", str(out["ratio"]["nearest"])] for line in lines)


def test_an_explorer_file_is_benched_and_bad_input_is_refused(tmp_path):
    from curiosity_mapper.actors.explorer import RegionNet, save_explorer
    from curiosity_mapper.actors.explorer.chooser import ChooserConfig

    rule = {"decay": 0.2, "threshold": 0.5, "tour": 8, "keep_m": 1.0, "tiny": 1.0}
    path = save_explorer(tmp_path / "prior.pt", RegionNet(), rule, ChooserConfig(), {})
    done = subprocess.run(
        cli_argv("bench", "explore", "--policy", f"{path},info-gain", "--world", "env1", "--json"),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout.strip().splitlines()[-1])
    assert doc["runs"][0]["policy"] == "prior" and doc["ratio"]["info-gain"] > 0
    bad = subprocess.run(
        cli_argv("bench", "explore", "--policy", "no-such.pt"), capture_output=True, text=True
    )
    assert bad.returncode == 2 and "no such file" in bad.stderr, bad.stderr


# Run in a fresh interpreter with numba's pool at two threads, whatever this
# machine's core count: numba's OpenMP layer sets OpenMP's thread count to
# its own at every parallel launch, and torch reads that count.
THREADS_AFTER_RBPF = """
import dataclasses, json, sys, numba, torch
from curiosity_mapper.evaluate import eval_config_for, make_policy
from curiosity_mapper.wiring import make_env

cfg = eval_config_for(sys.argv[1])[0]
env = make_env(dataclasses.replace(cfg, world="env1", pose_source="rbpf"))
policy = make_policy(sys.argv[1], env, 0)
obs, _ = env.reset(seed=0, options={"start": 0})
for _ in range(3):  # each step runs the RBPF's parallel kernels
    obs, *_ = env.step(policy(obs))
print(json.dumps([torch.get_num_threads(), numba.get_num_threads()]))
"""


@pytest.mark.parametrize(
    "policy", ["results/policies/explorer.pt", "results/policies/oracle_general.pt"]
)
def test_a_policy_file_keeps_one_thread_after_the_rbpf_updates(policy):
    """``make_policy`` gives a policy file one thread, and the in-process
    RBPF's updates must not give its net a second (they did: torch's count
    followed numba's after the first update)."""
    import os
    import sys

    done = subprocess.run(
        [sys.executable, "-c", THREADS_AFTER_RBPF, policy],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "NUMBA_NUM_THREADS": "2", "OMP_NUM_THREADS": "2"},
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.strip().splitlines()[-1]) == [1, 1]
