"""What every role process does the same way: log with its pid and role, and
turn SIGINT/SIGTERM into a stop event its loop watches."""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import NoReturn, TypeVar

T = TypeVar("T")

LOG_FORMAT = "%(asctime)s %(name)s[%(process)d] %(message)s"
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def stop_on_signals(stop: threading.Event, signals=STOP_SIGNALS) -> Callable[[], None]:
    """Make each of ``signals`` set ``stop``; returns a function that puts the
    previous handlers back.

    The handler does not call ``stop.set()`` itself. Python runs a signal
    handler in the main thread between two bytecodes, and the main thread of
    every role spends its life in ``stop.wait(...)``. When the signal lands
    while that wait holds the event's lock (on its way in or out),
    ``set()`` asks for the same lock in the same thread and the process
    hangs for good (measured: 1 in 15-40 SIGINTs to ``serve --follow``
    waiting for a learner, on a loaded host). So the handler only writes a
    byte to a pipe, which takes no lock, and a thread that reads the pipe
    sets the event."""
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)

    def relay() -> None:
        with contextlib.suppress(OSError):
            while os.read(read_fd, 64):  # b"": the write end closed by restore()
                stop.set()

    def on_signal(*_) -> None:
        with contextlib.suppress(OSError):  # a full pipe has a wake-up in it already
            os.write(write_fd, b"\0")

    thread = threading.Thread(target=relay, daemon=True, name="signals")
    thread.start()
    previous = {sig: signal.getsignal(sig) for sig in signals}
    for sig in signals:
        signal.signal(sig, on_signal)

    def restore() -> None:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        os.close(write_fd)
        thread.join(timeout=5.0)
        os.close(read_fd)

    return restore


@contextlib.contextmanager
def signals_set(stop: threading.Event, signals=STOP_SIGNALS) -> Iterator[None]:
    """While inside, each of ``signals`` sets ``stop`` (:func:`stop_on_signals`);
    the previous handlers come back on the way out."""
    restore = stop_on_signals(stop, signals)
    try:
        yield
    finally:
        restore()


def run_role(body: Callable[[threading.Event], T]) -> T:
    """Run ``body(stop)`` until it returns; signals set ``stop``. The handlers
    stay for the life of the process: a SIGTERM that reaches a role after its
    body returned (a launcher shutting everything down) must not kill it
    mid-exit."""
    logging.basicConfig(level=logging.INFO, format=LOG_FORMAT)
    stop = threading.Event()
    stop_on_signals(stop)
    return body(stop)


def serve_role(body: Callable[[threading.Event], object]) -> NoReturn:
    """:func:`run_role` for a service whose process ends with its body.

    Once the body has returned (its sessions closed, its files written), the
    logs and standard streams are flushed and the process exits 0 there,
    without the interpreter's teardown: after an actor's last log line that
    teardown (module finalisation, torch's and the Zenoh runtime's threads)
    took another second, and a stop must stop. Anything the body left running
    ends with it. An exception unwinds and reports as usual."""
    run_role(body)
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed pipe or stream
            stream.flush()
    os._exit(0)


def stop_processes(procs, timeout: float) -> None:
    """SIGTERM every process of ``procs`` still running, then wait for them
    all, ``timeout`` seconds in total; kill what outlives it."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout
    for p in procs:
        try:
            p.wait(timeout=max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def use_one_thread() -> None:
    """Run this thread's numba kernels and this process's torch ops on one
    thread each.

    Setting torch's count alone does not hold. numba's OpenMP threading
    layer sets OpenMP's thread count to numba's own at every parallel
    launch, and torch's CPU ops read that same count: the first RBPF update
    in the process undid ``torch.set_num_threads(1)``, and the explorer's
    CNN then ran on two threads (measured: its share of a replan on the
    small house took 100 ms beside two busy workers, against 3 ms). numba's
    count is per thread, so call this from the thread that drives the
    episode, after torch is imported."""
    import numba

    numba.set_num_threads(1)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


_compile_clock = None  # numba's TimingListener on its "numba:compile" events, once asked for
_compile_clock_lock = threading.Lock()


def compile_seconds() -> float:
    """Seconds numba has spent compiling in this process since the first
    call (the outermost of nested compiles; loading a kernel from numba's
    disk cache is no compile). A timing subtracts the difference across what
    it times: on a fresh clone the first run of a planner compiles its
    kernels (11 s over the explorer's first episode on env3: 62 ms a decision
    instead of 3)."""
    global _compile_clock
    if _compile_clock is None:
        with _compile_clock_lock:
            if _compile_clock is None:
                from numba.core import event  # numba only for the timings that ask

                class Clock(event.TimingListener):
                    def on_end(self, ev) -> None:
                        if self._depth > 0:  # not the end of a compile begun before it
                            super().on_end(ev)

                clock = Clock()
                event.register("numba:compile", clock)
                _compile_clock = clock
    return _compile_clock.duration if _compile_clock.done else 0.0
