"""``curiosity-mapper router``: a Zenoh router in a plain Python process.

The zenohd binary is not on PyPI; a session opened in router mode routes for
the peers and clients that connect to it, which is all a run needs.
"""

from __future__ import annotations

import logging
import os
import threading
from dataclasses import replace

from curiosity_mapper.common import keys
from curiosity_mapper.common.process import run_role
from curiosity_mapper.common.transport import ZenohOptions, open_session

log = logging.getLogger("router")


def main(zopts: ZenohOptions) -> None:
    if not zopts.listen:
        zopts = replace(zopts, listen=["tcp/127.0.0.1:7447"])
    run_role(lambda stop: _route(zopts, stop))


def _route(zopts: ZenohOptions, stop: threading.Event) -> None:
    with open_session(replace(zopts, mode="router")) as session:
        token = session.liveliness().declare_token(keys.alive(zopts.namespace, "router", "router"))
        log.info("router up (pid %d) listening on %s", os.getpid(), ", ".join(zopts.listen))
        stop.wait()
        token.undeclare()
    log.info("router stopped")
