"""``bench explore``: each policy's step times come from a whole real
episode, and the JSON carries what the contract names."""

import json
import subprocess

from curiosity_mapper.bench.explore import bench_explore
from curiosity_mapper.cli.base import cli_argv


def test_a_whole_episode_is_timed_for_every_policy_and_world():
    out = bench_explore(["info-gain", "nearest"], ["env1"], poses="truth")
    assert [r["policy"] for r in out["runs"]] == ["info-gain", "nearest"]
    for row in out["runs"]:
        assert row["steps"] > 20 and 0 < row["mean_ms"] <= row["p99_ms"] <= row["max_ms"]
        assert row["completeness"] > 0.5 and not row["crashed"]
    assert set(out["policies"]) == {"info-gain", "nearest"} and set(out["ratio"]) == {"nearest"}
    mean = out["policies"]["info-gain"]["mean_ms"]
    assert out["ratio"]["nearest"] == round(mean / out["policies"]["nearest"]["mean_ms"], 3)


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
