"""Frontier exploration baseline and the evaluation protocol."""

import json
import math
import subprocess

import numpy as np
import pytest

from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig
from curiosity_mapper.actors.frontier import (
    FrontierExplorer,
    frontier_cells,
    label_frontiers,
    label_frontiers_reference,
)
from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.evaluate import markdown_table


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


def room_grid(unknown: tuple[slice, slice], wall_x: int | None = None):
    """A 4 m x 4 m room, all seen (walls on its border), but ``unknown``;
    ``wall_x``: a full wall across it at that column."""
    grid = OccupancyGrid((80, 80), 0.05, (0.0, 0.0))
    grid.visits[:] = 5
    solid = np.zeros((80, 80), bool)
    solid[[0, -1], :] = solid[:, [0, -1]] = True
    if wall_x is not None:
        solid[:, wall_x] = True
    grid.hits[solid] = 5
    grid.visits[unknown] = 0
    grid.hits[unknown] = 0
    return grid


def pose_obs(x: float, y: float, theta: float = 0.0, beams: int = 80) -> np.ndarray:
    obs = np.zeros(beams + 10, np.float32)
    obs[beams : beams + 3] = x, y, theta
    return obs


def test_a_robot_inside_the_inflation_still_finds_its_way_out():
    grid = room_grid((slice(30, 50), slice(60, 70)))
    explorer = FrontierExplorer(lambda: grid)
    margin = explorer.cfg.robot_radius + explorer.cfg.inflation  # 0.35 m
    for gap in (0.5, 0.3, 0.25, 0.21):  # the robot's distance to the left wall's face
        x = 0.05 + gap  # the wall cell is 0.05 m wide
        found, dist = explorer.frontiers(grid, np.array([x, 2.0, 0.0]))
        assert found, f"no frontier at {gap} m from the wall (inflation to {margin} m)"
        assert found[0].distance < 4.0  # a path across the room, not a detour
    explorer.reset()
    first = explorer(pose_obs(0.05 + 0.25, 2.0))
    assert not explorer.finished and first[0] >= 0.0  # it drives, it did not give up


def test_a_blacklisted_goal_is_not_chosen_again_through_its_frontier():
    # The top-right quadrant unknown: one L-shaped frontier whose centroid
    # lies far (> 0.5 m) from the goal the robot drives to.
    grid = room_grid((slice(40, 79), slice(40, 79)))
    explorer = FrontierExplorer(lambda: grid)
    pose = np.array([1.0, 1.0, 0.0])
    (frontier,), _ = explorer.frontiers(grid, pose)
    gy, gx = frontier.goal
    goal = ((gx + 0.5) * 0.05, (gy + 0.5) * 0.05)
    assert math.dist(goal, frontier.centroid) > 0.5  # the case the old check missed
    explorer.blacklist.append(goal)
    found, _ = explorer.frontiers(grid, pose)
    assert all(
        math.dist(((f.goal[1] + 0.5) * 0.05, (f.goal[0] + 0.5) * 0.05), goal) >= 0.5 for f in found
    )


def test_unreachable_frontiers_make_it_turn_then_give_up():
    # A wall across the room: the unknown patch's frontier is behind it.
    grid = room_grid((slice(30, 50), slice(60, 70)), wall_x=40)
    explorer = FrontierExplorer(lambda: grid)
    obs = pose_obs(1.0, 2.0)
    actions = [explorer(obs) for _ in range(explorer.cfg.patience)]
    assert explorer.unreachable == 1 and not explorer.finished
    assert all(a[0] == 0.0 and a[1] > 0.0 for a in actions)  # turning in place
    for _ in range(2):
        last = explorer(obs)
    assert explorer.finished and not last.any()
    # With nothing unknown left it is finished at once.
    done = FrontierExplorer(lambda: room_grid((slice(0, 0), slice(0, 0))))
    assert not done(obs).any() and done.finished


def cli(*args, timeout=600):
    return subprocess.run(
        cli_argv(*args),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.integration
@pytest.mark.slow
def test_evaluate_frontier_with_the_rbpf_in_the_loop(tmp_path):
    proc = cli(
        "evaluate",
        "--policy",
        "frontier",
        "--world",
        "env1",
        "--starts",
        "2",
        "--runs",
        "1",
        "--out",
        str(tmp_path),
        "--json",
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    assert {
        "policy",
        "world",
        "runs",
        "completeness_mean",
        "completeness_std",
        "length_mean",
        "length_std",
    } <= set(doc)
    assert doc["world"] == "env1" and [r["start"] for r in doc["runs"]] == [0, 1]
    for r in doc["runs"]:
        assert r["completeness"] > 0.9 and not r["crashed"] and r["length_m"] > 3
        assert (tmp_path / r["picture"].split("/")[-1]).is_file()
    assert abs(doc["completeness_mean"] - np.mean([r["completeness"] for r in doc["runs"]])) < 1e-3
    assert "| env1 | frontier |" in (tmp_path / "frontier.md").read_text()


@pytest.mark.integration
def test_evaluate_a_policy_file_and_a_map_server_world(tmp_path):
    proc = cli(
        "evaluate",
        "--policy",
        "results/policies/curiosity_env1.pt",
        "--world",
        "common/maps/env3.yaml",
        "--starts",
        "1",
        "--runs",
        "2",
        "--max-actions",
        "25",
        "--out",
        str(tmp_path),
        "--json",
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(doc["runs"]) == 2 and all(r["actions"] <= 25 for r in doc["runs"])
    assert doc["per_world"]["env3"]["decision_ms_mean"] > 0


@pytest.mark.integration
def test_evaluate_refuses_bad_input():
    proc = cli("evaluate", "--policy", "nope.pt", "--world", "env1", "--starts", "1")
    assert proc.returncode == 2 and "no such file: nope.pt" in proc.stderr
    proc = cli("evaluate", "--policy", "random", "--world", "env1", "--starts", "9")
    assert proc.returncode == 2 and "has 4 starts, asked for 9" in proc.stderr


def test_markdown_table_has_one_row_per_world_and_policy():
    runs = [
        {
            "world": "env2",
            "completeness": 0.9,
            "length_m": 10.0,
            "crashed": False,
            "decision_ms": 1.0,
        }
    ]
    stats = {
        "completeness_mean": 0.9,
        "completeness_std": 0.0,
        "length_mean": 10.0,
        "length_std": 0.0,
        "crashes": 0,
        "decision_ms_mean": 1.0,
    }
    doc = {"runs": runs, "per_world": {"env2": stats}}
    table = markdown_table({"curiosity": doc, "frontier": doc})
    assert table.count("| env2 |") == 2 and "90.00 +- 0.00" in table


@pytest.mark.integration
@pytest.mark.slow
def test_reproduce_trains_evaluates_writes_results_and_resumes(tmp_path):
    from tests.test_distributed import SMALL

    args = [
        "reproduce",
        "--out",
        str(tmp_path),
        "--episodes",
        "1",  # fewer than the paper configuration's two actors: reproduce starts one
        "--variants",
        "sparse",
        "--start-modes",
        "fixed",
        "--eval-worlds",
        "env1",
        "--eval-starts",
        "1",
        "--eval-runs",
        "1",
        "--eval-max-actions",
        "15",
        "--baselines",
        "random",
        "--json",
        *[a.replace("--set=", "--train-set=") for a in SMALL],
    ]
    proc = cli(*args, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(doc["table"]) == {"sparse_fixed", "random"}
    results = (tmp_path / "RESULTS.md").read_text()
    assert "| sparse / fixed start | 1 (shorter than the paper's 400)" in results
    from curiosity_mapper.actors.guide import GuideConfig
    from curiosity_mapper.actors.noise import NoiseConfig

    noise, guide = NoiseConfig(), GuideConfig()
    row = next(line for line in results.splitlines() if line.startswith("| sparse / fixed"))
    how = (
        f"{noise.kind} annealed to {noise.final_scale:g} by v{noise.decay_until_version}"
        f" + {guide.kind} guide to v{guide.until_version}"
    )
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
    assert "| sparse / fixed start | 1 " in results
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


def test_evaluate_refuses_two_worlds_of_one_name(tmp_path):
    from curiosity_mapper.common.catalog import resolve_world
    from curiosity_mapper.common.world import save_world
    from curiosity_mapper.evaluate import evaluate

    a = save_world(resolve_world("env1"), tmp_path / "a" / "flat.yaml")
    b = save_world(resolve_world("env2"), tmp_path / "b" / "flat.yaml")
    for path in (a, b):  # both carry the name "flat"
        path.write_text(
            path.read_text().replace("name: env1", "name: flat").replace("name: env2", "name: flat")
        )
    with pytest.raises(ValueError, match="more than one world is named flat"):
        evaluate("random", [str(a), str(b)], 1, 1, None)


def test_results_carry_the_hand_kept_generalisation_summary(tmp_path):
    """``reproduce`` rewrites RESULTS.md; the general runs' summary (results/general/
    README.md) comes along, its links made relative to RESULTS.md."""
    from curiosity_mapper.reproduce import Plan, write_results

    plan = Plan(out=tmp_path, variants=["sparse"], start_modes=["fixed"])
    text = write_results(plan, {}, {}, {}, lambda results: "| table |")
    assert "training across apartments" not in text
    (tmp_path / "general").mkdir()
    (tmp_path / "general" / "README.md").write_text("Run [4](run4/README.md): 91 %.\n")
    text = write_results(plan, {}, {}, {}, lambda results: "| table |")
    assert "## Generalisation: training across apartments" in text
    assert "Run [4](general/run4/README.md): 91 %." in text
    assert (tmp_path / "RESULTS.md").read_text() == text
