"""The parts of ``bench train`` that decide what it reports (the runs
themselves are the benchmark, not a test)."""

import os
import subprocess
import sys
import time

import pytest

from curiosity_mapper.bench.train import Sample, cpu_seconds, steady
from curiosity_mapper.cli.base import cli_argv


@pytest.mark.integration
def test_cpu_seconds_reads_a_live_process_and_none_once_it_is_gone():
    spin = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import time\nt = time.process_time()\n"
            "while time.process_time() - t < 0.5: pass\ninput()",
        ],
        stdin=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 30
        while (cpu_seconds(spin.pid) or 0.0) < 0.4:
            assert time.monotonic() < deadline, "the child's CPU time never showed"
            time.sleep(0.05)
        assert cpu_seconds(spin.pid) < 30
    finally:
        spin.communicate(b"\n", timeout=30)
    assert cpu_seconds(spin.pid) is None
    assert cpu_seconds(os.getpid()) > 0


def _sample(t, wait, hold):
    return Sample(t, int(10 * t), int(10 * t), wait, hold, {"learner": t})


def test_the_window_starts_when_the_rate_limiter_holds_either_side():
    filling = [_sample(t, 0.0, 0.0) for t in range(5)]
    learner_bound = filling + [_sample(5 + t, 0.0, 1.0 + t) for t in range(4)]
    assert steady(learner_bound)[0].t == 4 and len(steady(learner_bound)) == 5
    actor_bound = filling + [_sample(5 + t, 0.5 * (t + 1), 0.0) for t in range(3)]
    assert steady(actor_bound)[0].t == 4
    assert steady(filling) == []  # never engaged: no steady window


@pytest.mark.integration
@pytest.mark.parametrize(
    "flags, message",
    [
        (["--actors", "0"], "must be >= 1"),
        (["--actors", "two"], "not a comma list"),
        (["--poses", "gps"], "use rbpf and/or truth"),
        (["--steps-per-actor", "500"], "--steps-per-actor >="),
    ],
)
def test_bad_flags_are_refused_before_anything_runs(flags, message):
    done = subprocess.run(
        cli_argv("bench", "train", *flags), capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2 and message in done.stderr, done.stderr
