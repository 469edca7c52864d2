"""experiments/trace_episode.py: the traced rows are the episode the env ran."""

from __future__ import annotations

import math

import pytest

from curiosity_mapper.common.errors import ConfigError
from tests.script_module import ROOT, load_script

POLICY = ROOT / "results" / "policies" / "curiosity_general.pt"


def _script():
    return load_script("trace_episode")


def test_trace_rows_follow_the_episode():
    mod = _script()
    rows, final = mod.trace(str(POLICY), "flat:100", 0, max_actions=25)
    assert len(rows) == 25
    assert [r["action"] for r in rows] == list(range(25))
    assert set(rows[0]) == set(mod.COLUMNS)
    # The robot moves and the map grows; the pose in one row is where the last
    # action of the previous row took it (0.4 m/s for 0.5 s at most).
    for a, b in zip(rows, rows[1:], strict=False):
        assert math.hypot(b["x"] - a["x"], b["y"] - a["y"]) <= 0.2 + 1e-3
        assert b["completeness"] >= a["completeness"] - 1e-9
    assert final >= rows[-1]["completeness"]
    assert rows[0]["cost_m"] != "" and rows[0]["cost_m"] > 0
    assert all(-1.0 <= r["downhill_slope"] <= 1.0 for r in rows)


def test_trace_refuses_a_test_world():
    with pytest.raises(ConfigError, match="test world"):
        _script().trace(str(POLICY), "env3")
