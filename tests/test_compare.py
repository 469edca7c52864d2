"""compare: its figures on hand-made traces, its ratios on known data, and a
tiny comparison end to end (files, cache, failures)."""

from __future__ import annotations

import importlib.machinery
import json
import math
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import bootstrap

from curiosity_mapper.cli import main
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.compare import Protocol, compare, resolve_policy
from curiosity_mapper.compare_metrics import (
    as_trace,
    coverage_auc,
    distance_to,
    held_completeness,
    paired_ratio,
    run_figures,
    summarise,
)

# (path m, completeness, actions): 90 % at 1 m, 95 % at 2 m, never 99 %
TRACE = as_trace([[0, 0.5, 0], [1, 0.9, 5], [2, 0.96, 10], [3, 0.97, 15]])


def test_distance_to_a_level_and_a_level_never_reached():
    assert distance_to(TRACE, 0.90) == {"m": 1.0, "actions": 5, "reached": True}
    assert distance_to(TRACE, 0.95) == {"m": 2.0, "actions": 10, "reached": True}
    # never reached: the run's full length, flagged
    assert distance_to(TRACE, 0.99) == {"m": 3.0, "actions": 15, "reached": False}
    figures = run_figures(TRACE)
    assert figures["path_99_m"] == 3.0 and figures["reached_99"] is False
    assert figures["completeness"] == 0.97 and figures["length_m"] == 3.0


def test_a_run_never_reaching_a_level_stays_in_the_totals():
    runs = [run_figures(TRACE), run_figures(as_trace([[0, 0.2, 0], [4, 0.995, 20]]))]
    for r in runs:
        r.update(crashed=False, actions=0, decision_ms=1.0, auc=0.5)
    s = summarise(runs)
    assert s["not_reached_99"] == 1 and s["reached_99_share"] == 0.5
    assert s["path_99_total"] == 3.0 + 4.0  # the miss counts at its full 3 m


def test_auc_holds_the_final_completeness_to_the_budget():
    ramp = as_trace([[0, 0.0, 0], [1, 0.5, 1], [2, 1.0, 2]])
    assert coverage_auc(ramp, 2.0) == pytest.approx(0.5)  # trapezoids 0.25 + 0.75, / 2
    # held at 1.0 from 2 m to 4 m: (1 + 2) / 4
    assert coverage_auc(ramp, 4.0) == pytest.approx(0.75)
    assert coverage_auc(ramp, 0.0) == 1.0  # no distance at all: the final value
    # turning in place (same distance, more completeness) adds no area
    turn = as_trace([[0, 0.2, 0], [0, 0.6, 1], [2, 0.6, 2]])
    assert coverage_auc(turn, 2.0) == pytest.approx(0.6)
    grid = np.array([0.0, 0.5, 1.0, 10.0])
    assert held_completeness(ramp, grid).tolist() == [0.0, 0.0, 0.5, 1.0]


def test_a_constant_ratio_gives_that_ratio_and_a_point_interval():
    ref = np.array([10.0, 20.0, 5.0, 8.0])
    r = paired_ratio(1.5 * ref, ref)
    assert r["geomean"] == pytest.approx(1.5)
    assert r["low"] == pytest.approx(1.5) and r["high"] == pytest.approx(1.5)
    assert r["real"] and r["pairs"] == 4


def test_the_ratio_interval_is_scipys_bootstrap_of_the_log_ratios():
    rng = np.random.default_rng(3)
    ref = rng.uniform(10, 30, 40)
    ratio = np.exp(rng.normal(np.log(0.8), 0.2, 40))
    r = paired_ratio(ratio * ref, ref)
    assert r["geomean"] == pytest.approx(math.exp(np.log(ratio).mean()))
    ci = bootstrap(
        (np.log(ratio),),
        np.mean,
        confidence_level=0.95,
        method="percentile",
        n_resamples=10_000,
        random_state=0,
    ).confidence_interval
    assert (r["low"], r["high"]) == pytest.approx((math.exp(ci.low), math.exp(ci.high)))
    assert r["high"] < 1 and r["real"]
    # halves and doubles in equal measure: no real difference
    even = paired_ratio([5.0, 20.0, 5.0, 20.0], [10.0, 10.0, 10.0, 10.0])
    assert even["geomean"] == pytest.approx(1.0) and even["low"] < 1 < even["high"]
    assert not even["real"]
    one = paired_ratio([2.0, 0.0], [1.0, 1.0])  # a zero length forms no ratio
    assert (one["pairs"], one["excluded"], one["low"]) == (1, 1, None)
    few = paired_ratio([2.0, 2.0, 2.0], [1.0, 1.0, 1.0])  # too few pairs for an interval
    assert few["geomean"] == pytest.approx(2.0) and few["low"] is None and not few["real"]


def test_an_unknown_policy_lists_the_names_there_are():
    with pytest.raises(ConfigError) as err:
        resolve_policy("nearst")
    for name in ("nearest", "explore-lite", "distance-advantage", "info-gain", "tsp", "random"):
        assert name in str(err.value)


def _tiny_policy(path, seed: int):
    import torch

    from curiosity_mapper.common.policy import Actor, policy_meta, save_policy
    from curiosity_mapper.common.spec import EnvironmentSpec

    torch.manual_seed(seed)
    spec = EnvironmentSpec(beams=80)
    return save_policy(path, Actor(spec.obs_dim, 8, 2, spec.scale()), policy_meta(spec, 8, 2))


@pytest.fixture
def fake_tours(monkeypatch):
    """The reference tour's interface with fixed lengths (the real ones take
    a while a map and have their own tests); a stand-in module where the real
    one is not installed."""
    try:
        from curiosity_mapper import reference_tour
    except ImportError:
        reference_tour = types.ModuleType("curiosity_mapper.reference_tour")
        reference_tour.__spec__ = importlib.machinery.ModuleSpec(reference_tour.__name__, None)
        reference_tour.__file__ = __file__
        monkeypatch.setitem(sys.modules, reference_tour.__name__, reference_tour)
    tour, bound = {"length_m": 20.0}, {"length_m": 5.0}
    monkeypatch.setattr(reference_tour, "oracle_tour", lambda world, pose: tour, raising=False)
    monkeypatch.setattr(reference_tour, "lower_bound", lambda world, pose: bound, raising=False)


PROTOCOL = Protocol(poses="truth", max_actions=25)


def test_compare_end_to_end_in_process(tmp_path, capsys, fake_tours):
    policy = _tiny_policy(tmp_path / "tiny.pt", 0)
    bad = tmp_path / "broken.yaml"
    bad.write_text("image: missing.pgm\n")
    out = tmp_path / "out"
    argv = ["compare", "--policies", f"explore-lite,random,{policy}", "--worlds"]
    argv += [f"flat:100,{bad}", "--starts", "1", "--poses", "truth", "--max-actions", "25"]
    argv += ["--workers", "1", "--out", str(out), "--json"]
    assert main(argv) == 1  # a world failed: reported, the others ran
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [f["world"] for f in doc["failures"]] == [str(bad)]
    assert "resolution" in doc["failures"][0]["error"]  # the reason
    s = doc["sets"]["flat:100"]
    assert set(s["summaries"]) == {"explore-lite", "random", "tiny"}
    assert all(v["runs"] == 1 for v in s["summaries"].values())
    assert s["best_classical"]["policy"] == "explore-lite"  # the only planner
    assert set(s["ratios"]) == {"random", "tiny"} and doc["reference"] == "explore-lite"
    assert s["tour_multiples"]["explore-lite"]["oracle_tour"]["pairs"] == 1
    assert "stopping_rule" in doc["protocol"] and doc["computed_jobs"] == 4  # 3 runs, 1 tour
    for key in ("json", "markdown", "bars", "curves flat:100"):
        assert (out / doc["files"][key].split("/")[-1]).is_file()
    table = (out / "compare.md").read_text()
    assert "25 actions" in table and "| tiny |" in table and "broken.yaml" in table
    report = json.loads((out / "compare.json").read_text())
    assert len(report["runs"]) == 3 and all(r["curve"] for r in report["runs"])

    def again():
        return compare(
            ["explore-lite", "random", str(policy)],
            "flat:100",
            starts=1,
            protocol=PROTOCOL,
            workers=1,
            out=out,
            log=lambda m: None,
        )

    capsys.readouterr()
    assert again()["computed_jobs"] == 0  # all from the cache
    assert "0/0" not in capsys.readouterr().err  # and no empty progress bar
    _tiny_policy(policy, 1)  # the same file name, other weights
    changed = again()
    assert changed["computed_jobs"] == 1  # only the changed policy's run
    assert changed["sets"]["flat:100"]["summaries"]["tiny"]["runs"] == 1


def test_no_world_loaded_is_an_error(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        compare(["random"], str(tmp_path / "none.yaml"), starts=1, protocol=PROTOCOL, out=tmp_path)


@pytest.mark.integration
def test_the_spawned_pool_gives_the_in_process_results(tmp_path):
    """Two workers (spawned processes) and one: the same runs, figure for figure."""
    kwargs = dict(starts=2, protocol=PROTOCOL, log=lambda m: None, tours=False)
    pooled = compare(["nearest", "random"], "flat:101", workers=2, out=tmp_path / "a", **kwargs)
    alone = compare(["nearest", "random"], "flat:101", workers=1, out=tmp_path / "b", **kwargs)
    assert pooled["computed_jobs"] == alone["computed_jobs"] == 4

    def runs(doc):
        rows = json.loads(Path(doc["files"]["json"]).read_text())["runs"]
        return sorted((r["policy"], r["start"], r["path_95_m"], r["completeness"]) for r in rows)

    assert runs(pooled) == runs(alone)


def _compile_after_a_parallel_launch() -> int:
    """In a pool worker: launch numba's threads (as the SLAM's cached parallel
    kernels do), then compile a new function (a planner's kernel the cache
    lacks); numba's threads for the worker's work."""
    import numba

    numba.get_num_threads()  # launches the thread pool

    @numba.njit
    def fresh(v):
        return v + 1

    fresh(1)
    return numba.get_num_threads()


def _init_with_numba_imported() -> None:
    """A worker of the CLI: the parent's main module, re-imported in the
    spawned child, has imported numba before the pool's initializer runs."""
    import numba  # noqa: F401

    from curiosity_mapper.compare import _worker_init

    _worker_init()


def test_a_worker_runs_on_one_thread_and_compiles_after_the_threads_launch():
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(1, initializer=_init_with_numba_imported) as pool:
        assert pool.apply(_compile_after_a_parallel_launch) == 1


def test_help_lists_compare_and_its_flags(capsys):
    for argv in (["--help"], ["compare", "--help"]):
        with pytest.raises(SystemExit) as done:
            main(argv)
        assert done.value.code == 0
    text = capsys.readouterr().out
    assert "compare" in text and "--reference" in text and "--workers" in text


def test_a_policy_changed_since_its_digest_is_not_run():
    from curiosity_mapper.compare import PolicyRef, WorldRef, run_job, run_job_spec

    stale = PolicyRef("random", "random", "random", "0000000000000000")
    job = run_job_spec(stale, WorldRef("flat:100", "flat:100", "x"), 0, 0, PROTOCOL)
    assert "changed during the comparison" in run_job(job)["error"]


def test_a_result_the_committed_results_hold_is_taken_not_run(tmp_path, fake_tours):
    """A job whose key a shipped cache holds comes from there (and into the
    run's own cache); --no-shipped runs it."""
    from curiosity_mapper.compare import execute, load_sets, plan_jobs, resolve_policies

    refs, _ = resolve_policies(["random"], None)
    sets, _ = load_sets("flat:100", 1)
    jobs = plan_jobs(refs, sets, 1, 1, PROTOCOL, tours=False)
    once = dict(starts=1, protocol=PROTOCOL, workers=1, log=lambda m: None, tours=False)
    first = compare(["random"], "flat:100", out=tmp_path / "shipped", **once)
    assert first["computed_jobs"] == 1
    logs = []
    results, computed = execute(
        jobs, tmp_path / "mine" / "cache", 1, logs.append, [tmp_path / "shipped" / "cache"]
    )
    assert computed == 0 and "1 from the committed results" in logs[0]
    assert (tmp_path / "mine" / "cache" / f"{jobs[0]['key']}.json").is_file()
    again = compare(["random"], "flat:100", out=tmp_path / "other", reuse_shipped=False, **once)
    assert again["computed_jobs"] == 1


def test_a_plus_joins_worlds_into_one_set():
    from curiosity_mapper.compare import load_sets

    sets, failures = load_sets("env2+env3,flat:validation:2+flat:5000,env1+no-such-world", 1)
    assert [w.name for w in sets["env2+env3"]] == ["env2", "env3"]
    assert [w.spec for w in sets["flat:validation:2+flat:5000"]] == [
        "flat:100",
        "flat:101",
        "flat:5000",
    ]
    assert [w.name for w in sets["env1+no-such-world"]] == ["env1"]  # the others go on
    assert failures[0]["world"] == "no-such-world"


def _run(path_95: float, reached: bool, crashed: bool) -> dict:
    run = {"completeness": 0.96, "length_m": path_95, "actions": 100, "auc": 0.7}
    for name in ("90", "95", "99"):
        run.update({f"path_{name}_m": path_95, f"reached_{name}": reached and name != "99"})
        run[f"actions_{name}"] = 100
    return {**run, "crashed": crashed, "decision_ms": 1.0}


def test_the_best_planners_line_says_when_short_runs_make_its_total():
    # A run that never reaches 95 % counts at its full length, however short
    # a crash made it: the best planner's line says how many such runs its
    # total holds, and says nothing where there are none.
    from curiosity_mapper.compare_metrics import summarise
    from curiosity_mapper.compare_table import _set_section

    def section(runs):
        summary = summarise(runs)
        s = {
            "worlds": ["w"],
            "best_classical": {"policy": "nearest", "path_95_total": summary["path_95_total"]},
            "summaries": {"nearest": summary},
            "ratios": {},
            "tour_multiples": {},
            "vs_best_classical": {},
            "reference_tours": {},
        }
        return "\n".join(_set_section("w", s, "nearest"))

    clean = section([_run(10.0, True, False), _run(12.0, True, False)])
    assert "Best classical planner: **nearest** (total path to 95 % 22.0 m)." in clean
    assert "never reached" not in clean
    short = section([_run(3.0, False, True), _run(12.0, True, False), _run(9.0, False, False)])
    assert "counts 2 run(s) that never reached 95 % at their full length; 1 of its runs" in short


def test_the_ratio_to_the_best_planner_is_also_given_over_the_pairs_both_reached():
    # A crash after 3 m counts as a 3 m path to 95 %: over all pairs the
    # policy looks 2.5 x as long on that world; over the pairs in which both
    # runs reached 95 % only the other worlds count. Built through the
    # report, with the best planner as the reference and not.
    import numpy as np

    from curiosity_mapper.compare import PolicyRef, WorldRef
    from curiosity_mapper.compare_report import _set_report
    from curiosity_mapper.compare_table import _set_section

    def row(path_95: float, reached: bool, crashed: bool) -> dict:
        end = 0.96 if reached else 0.9
        trace = np.array([[0.0, 0.1, 0], [path_95, end, 100]])
        return {**_run(path_95, reached, crashed), "_trace": trace, "completeness": end}

    worlds = [WorldRef(w, w, "x") for w in ("w1", "w2", "w3")]
    best = {"w1": row(3.0, False, True), "w2": row(10.0, True, False), "w3": row(20.0, True, False)}
    mine = {"w1": row(7.5, True, False), "w2": row(9.0, True, False), "w3": row(18.0, True, False)}
    rows = {("nearest", w, 0, 0): {**r, "world": w, "start": 0} for w, r in best.items()}
    rows.update({("mine", w, 0, 0): {**r, "world": w, "start": 0} for w, r in mine.items()})
    nearest = PolicyRef("nearest", "nearest", "planner", "0")
    policies = [nearest, PolicyRef("mine.pt", "mine", "explorer", "0")]
    for ref in (nearest, PolicyRef("random", "random", "random", "0")):
        refs = policies if ref is nearest else [*policies, ref]
        s = _set_report(refs, ref, worlds, rows, {})
        every, reached = s["vs_best_classical"]["mine"], s["vs_best_classical_both_reached"]["mine"]
        assert every["pairs"] == 3 and reached["pairs"] == 2
        assert reached["geomean"] == pytest.approx(0.9)
        assert every["geomean"] == pytest.approx((2.5 * 0.9 * 0.9) ** (1 / 3))
        text = "\n".join(_set_section("w", s, ref.label))
        assert "/ nearest over the pairs in which both runs reached 95 %" in text
        assert "- mine: 0.90 (2 pairs)" in text
    clean = {k: r for k, r in rows.items() if k[1] != "w1"}  # nothing dropped: not repeated
    s = _set_report(policies, nearest, worlds[1:], clean, {})
    assert "both runs reached" not in "\n".join(_set_section("w", s, "nearest"))


def test_a_share_of_runs_prints_to_a_tenth_where_it_is_not_whole():
    """199 of 200 runs past 95 % printed as 100 (rounding half to even) while
    the docs, from the JSON, said 99.5."""
    from curiosity_mapper.compare_table import _share

    assert [_share(x) for x in (0.995, 0.945, 1.0, 0.0, 0.5)] == ["99.5", "94.5", "100", "0", "50"]
