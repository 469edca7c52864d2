"""Frontier exploration baseline and the evaluation protocol."""

import json
import subprocess
import sys

import numpy as np
import pytest

from actors.env import ApartmentExploreEnv, EnvConfig
from actors.evaluate import markdown_table
from actors.frontier import (
    FrontierExplorer,
    frontier_cells,
    label_frontiers,
    label_frontiers_reference,
)


@pytest.mark.parametrize("seed", range(5))
def test_labelling_kernel_matches_its_twin(seed):
    mask = np.random.default_rng(seed).random((40, 55)) < 0.3
    fast, n_fast = label_frontiers(mask)
    slow, n_slow = label_frontiers_reference(mask)
    assert n_fast == n_slow
    # same partition (labels may be numbered differently)
    pairs = set(zip(fast[mask].tolist(), slow[mask].tolist(), strict=True))
    assert len(pairs) == n_fast and (fast[~mask] == -1).all()


def test_frontier_cells_are_unknown_cells_next_to_free_ones():
    known = np.zeros((5, 6), bool)
    known[:, :3] = True
    free = known.copy()
    free[2, 2] = False  # a wall cell on the edge of the known area
    f = frontier_cells(free, known)
    assert f[:, 3].tolist() == [True, True, False, True, True]  # not next to the wall cell
    assert not f[:, 4:].any() and not f[:, :3].any()


def test_frontier_explorer_maps_env2_and_stops():
    env = ApartmentExploreEnv(EnvConfig(world="env2", pose_source="truth", completeness_goal=1.0))
    explorer = FrontierExplorer(env.pose_source.map)
    obs, info = env.reset(seed=0)
    done = False
    while not done and not explorer.finished:
        obs, _, terminated, truncated, info = env.step(explorer(obs))
        done = terminated or truncated
    assert explorer.finished and not info["crashed"]
    assert env.map_completeness() > 0.97 and info["actions"] < 300


def cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "common.cli", *args], capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip


@pytest.mark.slow
def test_evaluate_frontier_with_the_rbpf_in_the_loop(tmp_path):
    proc = cli("evaluate", "--policy", "frontier", "--world", "env1", "--starts", "2", "--runs",
               "1", "--out", str(tmp_path), "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    assert {"policy", "world", "runs", "completeness_mean", "completeness_std", "length_mean",
            "length_std"} <= set(doc)  # fmt: skip
    assert doc["world"] == "env1" and [r["start"] for r in doc["runs"]] == [0, 1]
    for r in doc["runs"]:
        assert r["completeness"] > 0.9 and not r["crashed"] and r["length_m"] > 3
        assert (tmp_path / r["picture"].split("/")[-1]).is_file()
    assert abs(doc["completeness_mean"] - np.mean([r["completeness"] for r in doc["runs"]])) < 1e-3
    assert "| env1 | frontier |" in (tmp_path / "frontier.md").read_text()


def test_evaluate_a_policy_file_and_a_map_server_world(tmp_path):
    proc = cli("evaluate", "--policy", "results/policies/curiosity_env1.pt", "--world",
               "common/maps/env3.yaml", "--starts", "1", "--runs", "2", "--max-actions", "25",
               "--out", str(tmp_path), "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(doc["runs"]) == 2 and all(r["actions"] <= 25 for r in doc["runs"])
    assert doc["per_world"]["env3"]["decision_ms_mean"] > 0


def test_evaluate_refuses_bad_input():
    proc = cli("evaluate", "--policy", "nope.pt", "--world", "env1", "--starts", "1")
    assert proc.returncode == 2 and "no such file: nope.pt" in proc.stderr
    proc = cli("evaluate", "--policy", "random", "--world", "env1", "--starts", "9")
    assert proc.returncode == 2 and "has 4 starts, asked for 9" in proc.stderr


def test_markdown_table_has_one_row_per_world_and_policy():
    runs = [{"world": "env2", "completeness": 0.9, "length_m": 10.0, "crashed": False,
             "decision_ms": 1.0}]  # fmt: skip
    stats = {"completeness_mean": 0.9, "completeness_std": 0.0, "length_mean": 10.0,
             "length_std": 0.0, "crashes": 0, "decision_ms_mean": 1.0}  # fmt: skip
    doc = {"runs": runs, "per_world": {"env2": stats}}
    table = markdown_table({"curiosity": doc, "frontier": doc})
    assert table.count("| env2 |") == 2 and "90.00 +- 0.00" in table


@pytest.mark.slow
def test_reproduce_trains_evaluates_writes_results_and_resumes(tmp_path):
    from tests.test_distributed import SMALL

    args = ["reproduce", "--out", str(tmp_path), "--episodes", "2", "--variants", "sparse",
            "--start-modes", "fixed", "--eval-worlds", "env1", "--eval-starts", "1",
            "--eval-runs", "1", "--eval-max-actions", "15", "--baselines", "random", "--json",
            *[a.replace("--learner-arg=", "--train-arg=--learner-arg=").replace(
                "--slam-arg=", "--train-arg=--slam-arg=") for a in SMALL]]  # fmt: skip
    proc = cli(*args, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(doc["table"]) == {"sparse_fixed", "random"}
    results = (tmp_path / "RESULTS.md").read_text()
    assert "| sparse / fixed start | 2 (shorter than the paper's 400)" in results
    from actors.guide import GuideConfig
    from actors.noise import NoiseConfig

    noise, guide = NoiseConfig(), GuideConfig()
    row = next(line for line in results.splitlines() if line.startswith("| sparse / fixed"))
    how = (f"{noise.kind} annealed to {noise.final_scale:g} by v{noise.decay_until_version}"
           f" + {guide.kind} guide to v{guide.until_version}")  # fmt: skip
    assert row.endswith(f"| {how} |"), row  # the launch record says how
    assert "| env1 | sparse_fixed |" in results and "| env1 | random |" in results
    assert (tmp_path / "figure4_fixed.png").is_file()
    assert (tmp_path / "policies" / "sparse_fixed.pt").is_file()
    again = cli(*args, timeout=300)  # everything is there: nothing is trained or run again
    assert again.returncode == 0 and "already, skipped" in again.stderr
    assert again.stderr.count("cached") == 2
    tabulate = [a.replace("sparse", "sparse,oracle") for a in args] + ["--no-train"]
    proc = cli(*tabulate, timeout=300)  # oracle was never trained: left out, not trained now
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "oracle/fixed: not trained, left out" in proc.stderr and "training" not in proc.stderr
    assert "| oracle / fixed start | not trained | - | - |" in (tmp_path / "RESULTS.md").read_text()
    assert not (tmp_path / "runs" / "oracle_fixed").exists()
    # A partial invocation keeps what is on record: sparse and random stay in
    # RESULTS.md from their cached evaluations although neither is named.
    only = [a.replace("sparse", "oracle").replace("random", "") for a in args] + ["--no-train"]
    proc = cli(*only, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = (tmp_path / "RESULTS.md").read_text()
    assert "| sparse / fixed start | 2 " in results
    assert "| env1 | sparse_fixed |" in results and "| env1 | random |" in results
    assert "[evaluate]" not in proc.stderr  # nothing evaluated again
    # Under another protocol the cached evaluation no longer holds: named, not shown.
    other = [a if a != "15" else "14" for a in only]
    proc = cli(*other, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = (tmp_path / "RESULTS.md").read_text()
    assert "| env1 | sparse_fixed |" not in results and "14 actions" in results
    assert "no evaluation under this protocol for these weights): sparse_fixed." in results
    bad = cli(*[a.replace("--baselines", "--baselines=oops,") for a in args if a != "random"])
    assert bad.returncode != 0 and "unknown baselines ['oops']" in bad.stderr
