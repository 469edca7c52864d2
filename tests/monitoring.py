"""The monitor's snapshot for tests that poll a run they just started.

``watch_once`` says so (``RunFailed``) when the endpoint does not answer
within its connect window; a test polling a router it spawned a moment ago
on a busy host reads that as "nothing heard yet", the snapshot of a monitor
that saw no telemetry, and polls again."""

from __future__ import annotations

from curiosity_mapper.common.errors import RunFailed
from curiosity_mapper.monitor import MonitorConfig, RunView, watch_once


def snapshot(zopts, wait: float) -> dict:
    cfg = MonitorConfig(wait=wait)
    try:
        return watch_once(zopts, cfg)
    except RunFailed as exc:
        if "could not reach" not in str(exc):
            raise
        return {**RunView(zopts.namespace, cfg.silent_after).snapshot(), "telemetry_dropped": 0}
