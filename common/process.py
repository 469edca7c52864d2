"""What every role process does the same way: log with its pid and role, and
turn SIGINT/SIGTERM into a stop event its loop watches."""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

LOG_FORMAT = "%(asctime)s %(name)s[%(process)d] %(message)s"


def run_role(body: Callable[[threading.Event], T]) -> T:
    """Run ``body(stop)`` until it returns; signals set ``stop``."""
    logging.basicConfig(level=logging.INFO, format=LOG_FORMAT)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return body(stop)
