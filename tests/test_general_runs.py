"""experiments/general_runs.py paths: validation paths against frontier's."""

from __future__ import annotations

import json

import pytest

from tests.script_module import load_script


def _run(tmp_path, per_run):
    seed = tmp_path / "run" / "s0"
    seed.mkdir(parents=True)
    snap = {"updates": 10000, "completeness_mean": 0.9, "crashes": 1, "at_limit": 0, "runs": 2}
    snap["per_run"] = per_run
    (seed / "validation.json").write_text(json.dumps({"snapshots": [snap]}))
    frontier = tmp_path / "pb.json"
    rows = [{"world": "flat:100", "frontier_m": 10.0}, {"world": "flat:101", "frontier_m": 30.0}]
    frontier.write_text(json.dumps({"rows": rows}))
    return tmp_path / "run", frontier


def test_paths_is_the_sum_of_metres_over_frontiers(tmp_path, capsys):
    run, frontier = _run(
        tmp_path,
        [{"world": "flat:100", "length_m": 20.0}, {"world": "flat:101", "length_m": 30.0}],
    )
    load_script("general_runs").paths([run], frontier)
    out = capsys.readouterr().out
    assert "run s0   10k:  90.0 %,  1 crashes,  0 at the limit /2" in out
    assert "path 1.25 x frontier's" in out  # (20 + 30) / (10 + 30)


def test_paths_refuses_flats_frontier_was_not_measured_on(tmp_path):
    run, frontier = _run(tmp_path, [{"world": "flat:150", "length_m": 20.0}])
    with pytest.raises(SystemExit, match="flat:150"):
        load_script("general_runs").paths([run], frontier)
