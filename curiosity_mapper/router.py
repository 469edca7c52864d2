"""``curiosity-mapper router``: a Zenoh router in a plain Python process.

The zenohd binary is not on PyPI; a session opened in router mode routes for
the peers and clients that connect to it, which is all a run needs.
"""

from __future__ import annotations

import logging
import os
import threading
from dataclasses import replace

import zenoh

from curiosity_mapper.common.errors import RunFailed
from curiosity_mapper.common.presence import claim
from curiosity_mapper.common.process import serve_role
from curiosity_mapper.common.transport import ZenohOptions, open_session, zenoh_reason

log = logging.getLogger("router")


def main(zopts: ZenohOptions) -> None:
    if not zopts.listen:
        zopts = replace(zopts, listen=["tcp/127.0.0.1:7447"])
    serve_role(lambda stop: _route(zopts, stop))


CLOSE_TIMEOUT_S = 15.0


def _route(zopts: ZenohOptions, stop: threading.Event) -> None:
    try:
        session = open_session(replace(zopts, mode="router"))
    except zenoh.ZError as exc:  # a bad endpoint, a port taken
        raise RunFailed(
            f"cannot listen on {', '.join(zopts.listen)}: {zenoh_reason(exc)}"
        ) from None
    token, _ = claim(session, zopts.namespace, "router", "router")
    log.info("router up (pid %d) listening on %s", os.getpid(), ", ".join(zopts.listen))
    stop.wait()
    token.undeclare()
    # A router holds nothing to save, and once in a suite run its session's
    # close did not return for 90 s while its last clients were leaving: it
    # gets a bounded time, then the process ends anyway (a stop must stop).
    closer = threading.Thread(target=session.close, name="close", daemon=True)
    closer.start()
    closer.join(CLOSE_TIMEOUT_S)
    if closer.is_alive():
        log.warning("zenoh session did not close within %.0f s; exiting", CLOSE_TIMEOUT_S)
        logging.shutdown()
        os._exit(0)
    log.info("router stopped")
