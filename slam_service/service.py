"""``curiosity-mapper slam``: the SLAM service as its own process.

Serves a queryable at ``<ns>/slam/<service_id>/rpc`` and declares the
liveliness token ``<ns>/alive/slam/<service_id>``. Actors discover live
services by that token and pick theirs by rendezvous hashing of their actor id
over the live service ids, so several services share the actors evenly and an
actor keeps its service while the set does not change.

The Zenoh callback only enqueues the query; one worker thread (this process's
main thread) decodes, runs the filter and replies, so a slow request never
blocks Zenoh and a bad one only gets an error reply. Every ``status_every``
seconds the service publishes its counters on ``<ns>/slam/<service_id>/status``
(telemetry: dropped under congestion, never waited for).
"""

from __future__ import annotations

import logging
import os
import threading
import time

import zenoh

from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import encode
from curiosity_mapper.common.presence import claim, ensure_free
from curiosity_mapper.common.process import serve_role
from curiosity_mapper.common.transport import QueryInbox, ZenohOptions, answer, open_session
from curiosity_mapper.slam_service.sessions import SessionTable, SlamServiceConfig

log = logging.getLogger("slam")


def serve(cfg: SlamServiceConfig, zopts: ZenohOptions, stop: threading.Event | None = None) -> None:
    stop = stop or threading.Event()
    if cfg.threads > 0:
        import numba

        numba.set_num_threads(min(cfg.threads, numba.config.NUMBA_NUM_THREADS))
    table = SessionTable(cfg)
    inbox = QueryInbox(maxsize=1024)
    warm_up(cfg)
    with open_session(zopts, stop=stop) as session:
        ns = zopts.namespace
        ensure_free(session, ns, "slam", cfg.service_id)  # before serving its rpc
        queryable = session.declare_queryable(keys.slam_rpc(ns, cfg.service_id), inbox.callback())
        token, _ = claim(session, ns, "slam", cfg.service_id)
        status_pub = session.declare_publisher(
            keys.slam_status(ns, cfg.service_id), congestion_control=zenoh.CongestionControl.DROP
        )
        log.info("slam service %s up (pid %d, namespace %s)", cfg.service_id, os.getpid(), ns)
        last_sweep = last_status = time.monotonic()
        while not stop.is_set():
            taken = inbox.take(timeout=0.2)
            if taken is not None:
                _, query, payload = taken
                answer(query, *table.handle(payload))
                del query, taken  # dropping it sends the final reply
            if time.monotonic() - last_sweep > 5.0:
                for name in table.expire_idle():
                    log.info("freed idle session %s", name)
                last_sweep = time.monotonic()
            if time.monotonic() - last_status >= cfg.status_every:
                stats = {**table.stats(), "queue_dropped": inbox.dropped, "queued": inbox.qsize()}
                status_pub.put(encode("status", role="slam", id=cfg.service_id, stats=stats))
                last_status = time.monotonic()
        status_pub.undeclare()
        token.undeclare()
        queryable.undeclare()
        log.info("slam service %s stopped: %s", cfg.service_id, table.stats())


def warm_up(cfg: SlamServiceConfig) -> None:
    """Compile every kernel (numba caches them on disk, but a fresh checkout
    compiles for tens of seconds) before the service says it is alive, so no
    actor's first request waits behind the compiler."""
    import numpy as np

    from curiosity_mapper.slam_service.rbpf import RBPF, MapSpec, RbpfConfig

    t0 = time.perf_counter()
    tiny = RbpfConfig(**{**cfg.rbpf.__dict__, "particles": 4})
    f = RBPF(tiny, MapSpec((60, 60), 0.05, (0.0, 0.0), 100), seed=0)
    ranges = np.full(tiny.beams, 1.0)
    f.start(np.array([1.5, 1.5, 0.0]), np.zeros(3), ranges)
    for k in range(1, 4):
        f.update(np.array([0.1 * k, 0.0, 0.1 * k]), ranges)
    f._resample(np.full(4, 0.25))  # compiles the copy kernel too
    log.info("kernels ready in %.1f s", time.perf_counter() - t0)


def main(cfg: SlamServiceConfig, zopts: ZenohOptions) -> None:
    """Run until SIGINT/SIGTERM."""
    serve_role(lambda stop: serve(cfg, zopts, stop))
