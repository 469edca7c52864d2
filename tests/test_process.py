"""The roles' signal handling: SIGINT or SIGTERM sets the stop event even
when it lands while the main thread holds that event's lock, and the
previous handlers come back afterwards."""

import signal
import subprocess
import sys
import textwrap
import threading

import pytest

from curiosity_mapper.common.process import signals_set

# The race, made certain: the signal lands while the main thread holds the
# event's lock, as ``stop.wait()`` does on its way in and out. A handler that
# called ``stop.set()`` itself would wait for that lock forever.
RACE = textwrap.dedent(
    """
    import signal, threading
    from curiosity_mapper.common.process import signals_set

    stop = threading.Event()
    with signals_set(stop):
        for sig in (signal.SIGINT, signal.SIGTERM):
            stop.clear()
            with stop._cond:
                signal.raise_signal(sig)
            print(sig.name, stop.wait(10.0), flush=True)
    """
)


@pytest.mark.integration
def test_a_signal_that_lands_while_the_stop_event_is_locked_still_stops():
    proc = subprocess.run([sys.executable, "-c", RACE], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["SIGINT", "True", "SIGTERM", "True"]


def test_the_previous_handlers_come_back_and_nothing_is_left_running():
    def mine(*_):
        return None

    before = signal.signal(signal.SIGINT, mine)
    try:
        stop = threading.Event()
        threads = threading.active_count()
        with signals_set(stop, (signal.SIGINT,)):
            assert signal.getsignal(signal.SIGINT) is not mine
            signal.raise_signal(signal.SIGINT)
            assert stop.wait(10.0)
        assert signal.getsignal(signal.SIGINT) is mine
        assert threading.active_count() == threads  # the relay thread ended
    finally:
        signal.signal(signal.SIGINT, before)


@pytest.mark.integration
def test_a_role_survives_a_late_sigterm_after_its_body_returned():
    """A launcher's shutdown may reach a role that is already on its way
    out: the signal must not kill it with -15 instead of a clean exit."""
    script = textwrap.dedent(
        """
        import signal
        from curiosity_mapper.common.process import run_role

        print(run_role(lambda stop: "done"), flush=True)
        signal.raise_signal(signal.SIGTERM)
        print("still here", flush=True)
        """
    )
    argv = [sys.executable, "-c", script]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split("\n")[:2] == ["done", "still here"]


@pytest.mark.integration
def test_a_service_role_ends_with_its_body_and_loses_no_output():
    """``serve_role`` ends the process once the body returns: a thread the
    body left behind does not hold the exit, and what was printed or logged
    without a flush still comes out."""
    script = textwrap.dedent(
        """
        import logging, threading, time
        from curiosity_mapper.common.process import serve_role

        def body(stop):
            threading.Thread(target=time.sleep, args=(120,)).start()  # not a daemon
            print("printed, not flushed")
            logging.getLogger("role").info("logged")

        serve_role(body)
        print("never")
        """
    )
    argv = [sys.executable, "-c", script]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "printed, not flushed\n"
    assert "role[" in proc.stderr and "logged" in proc.stderr


@pytest.mark.integration
def test_a_service_role_that_fails_still_reports_it():
    script = textwrap.dedent(
        """
        from curiosity_mapper.common.process import serve_role

        def body(stop):
            raise RuntimeError("the body failed")

        serve_role(body)
        """
    )
    argv = [sys.executable, "-c", script]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert "RuntimeError: the body failed" in proc.stderr


@pytest.mark.integration
def test_a_role_waiting_for_its_router_stops_on_sigterm_and_joins_one_that_comes_up(tmp_path):
    """zenoh's open blocks in native code, where no signal handler runs: a
    role waiting for a router that was not there ignored SIGTERM until
    killed. It waits in slices now, and still joins a router that comes up."""
    import time

    from curiosity_mapper.cli.base import cli_argv
    from curiosity_mapper.common.transport import free_tcp_port

    def learner(port, out):
        argv = cli_argv(
            "learner", "--config", "quickstart", "--out", str(out),
            "--connect", f"tcp/127.0.0.1:{port}", "--namespace", f"wait{port}",
        )  # fmt: skip
        return subprocess.Popen(argv, stderr=subprocess.PIPE, text=True)

    port = free_tcp_port()
    waiting = learner(port, tmp_path / "a")
    time.sleep(4.0)
    t0 = time.monotonic()
    waiting.send_signal(signal.SIGTERM)
    assert waiting.wait(timeout=30) == 0
    assert time.monotonic() - t0 < 5.0
    assert f"stopped while waiting for tcp/127.0.0.1:{port}" in waiting.stderr.read()

    port = free_tcp_port()
    joining = learner(port, tmp_path / "b")
    time.sleep(4.0)  # the learner waits in its slices before the router is up
    router = subprocess.Popen(
        cli_argv("router", "--listen", f"tcp/127.0.0.1:{port}", "--namespace", f"wait{port}")
    )
    try:
        lines = []
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not any("learner up" in x for x in lines):
            lines.append(joining.stderr.readline())
        assert any("learner up" in x for x in lines), lines[-5:]
    finally:
        for p in (joining, router):
            p.send_signal(signal.SIGTERM)
            p.wait(timeout=60)


class _CompilingPolicy:
    """Turns in place; its first decision compiles a kernel no cache holds."""

    finished = False

    def __init__(self) -> None:
        import numba

        self.kernel = numba.njit(lambda x: x * 2.0 + 1.0)  # compiled on the first call

    def reset(self) -> None:
        pass

    def __call__(self, obs):
        import numpy as np

        return np.array([0.0, self.kernel(0.5) - 2.0], np.float32)


def test_a_decision_is_timed_without_numba_compiling_its_kernels():
    """On a fresh clone the first episode compiled the explorer's kernels
    inside its decisions: 62 ms a decision reported instead of 3."""
    from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig
    from curiosity_mapper.common.process import compile_seconds
    from curiosity_mapper.evaluate import run_episode

    env = ApartmentExploreEnv(EnvConfig(world="env1", start="fixed", max_actions=20))
    policy, before = _CompilingPolicy(), compile_seconds()
    first = run_episode(env, policy, 0, 0)
    assert first["compile_s"] > 0.01 and compile_seconds() - before >= first["compile_s"] - 1e-3
    # what was compiled is not in the decisions' time: 20 decisions of a few us
    assert first["decision_ms"] * 20 / 1000 < first["compile_s"] / 2, first
    assert run_episode(env, policy, 0, 0)["compile_s"] == 0.0  # compiled once
