"""The SLAM service's session table, independent of the transport.

:meth:`SessionTable.handle` takes a request payload and returns the reply
payload (or an error payload saying why). One session = one RBPF = one actor
episode; sessions idle longer than the timeout are freed.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from curiosity_mapper.common.codec import CodecError, Message, decode, encode, error_payload
from curiosity_mapper.common.config import param
from curiosity_mapper.slam_service.rbpf import RBPF, MapSpec, RbpfConfig

REQUESTS = ("slam.open", "slam.update", "slam.close", "slam.map", "slam.stats")


@dataclass
class SlamServiceConfig:
    """The SLAM service process."""

    service_id: str = param("slam0", "this service's id (actors pick services by id)")
    idle_timeout: float = param(300.0, "free sessions idle longer than this, seconds")
    max_sessions: int = param(8, "sessions held at once (each holds particles x map cells)")
    max_cells: int = param(1_000_000, "largest map (cells) a session may ask for")
    status_every: float = param(2.0, "seconds between status messages (telemetry)")
    trajectory: int = param(5000, "pose estimates kept per session for map snapshots")
    threads: int = param(
        0,
        "threads the filter's particle kernels use (0: one per core; train --local gives "
        "it what the learner leaves, 1 on two cores)",
    )
    rbpf: RbpfConfig = field(default_factory=RbpfConfig)


@dataclass
class Session:
    filter: RBPF
    last_used: float
    trajectory: deque  # the filter's pose estimates since the session (re)opened
    seq: int = -1
    updates: int = 0


class RequestError(Exception):
    """A well-formed request that cannot be served (unknown session, too big...)."""


class SessionTable:
    def __init__(self, cfg: SlamServiceConfig, clock=time.monotonic) -> None:
        self.cfg = cfg
        self.clock = clock
        self.sessions: dict[str, Session] = {}
        self.rejected = 0
        self.served = 0
        self.expired = 0
        self.processed = 0
        self._latency = deque(maxlen=2000)  # (end time, seconds) of recent requests
        self._processed_at = deque(maxlen=2000)  # end times of recent processed updates

    def handle(self, payload) -> tuple[bool, bytes]:
        """Serve one request: (ok, reply payload). Never raises for bad input;
        a refused request gets an ``error`` message that says why."""
        t0 = time.perf_counter()
        try:
            msg = decode(payload, expect=REQUESTS)
            reply = getattr(self, "_" + msg.kind.split(".")[1])(msg)
        except (CodecError, RequestError, ValueError) as exc:
            self.rejected += 1
            return False, error_payload(str(exc))
        self.served += 1
        self._latency.append((self.clock(), time.perf_counter() - t0))
        return True, reply

    def expire_idle(self) -> list[str]:
        now = self.clock()
        gone = [k for k, s in self.sessions.items() if now - s.last_used > self.cfg.idle_timeout]
        for k in gone:
            del self.sessions[k]
        self.expired += len(gone)
        return gone

    # -- operations -------------------------------------------------------------

    def _open(self, msg: Message) -> bytes:
        """Open a session, or restart an existing one for a new episode."""
        name = msg["session"]
        shape = tuple(int(v) for v in msg["shape"])
        if min(shape) < 8 or shape[0] * shape[1] > self.cfg.max_cells:
            raise RequestError(f"map shape {shape} is outside 8x8 .. {self.cfg.max_cells} cells")
        if not msg["resolution"] > 0:
            raise RequestError(f"resolution must be > 0, got {msg['resolution']}")
        if msg["complete_cells"] < 1:
            raise RequestError("complete_cells must be >= 1")
        self._check_ranges(msg["ranges"])
        spec = MapSpec(shape, msg["resolution"], tuple(msg["origin"]), msg["complete_cells"])
        self.expire_idle()
        session = self.sessions.get(name)
        if session is None or session.filter.spec.shape != spec.shape:
            if session is None and len(self.sessions) >= self.cfg.max_sessions:
                raise RequestError(
                    f"service {self.cfg.service_id} is full ({self.cfg.max_sessions} sessions)"
                )
            session = Session(
                RBPF(self.cfg.rbpf, spec),
                self.clock(),
                deque(maxlen=self.cfg.trajectory),
            )
            self.sessions[name] = session
        else:
            session.filter.spec = spec
        result = session.filter.start(
            msg["initial_pose"], msg["odometry"], msg["ranges"], seed=msg.get("seed", 0)
        )
        session.seq, session.last_used = -1, self.clock()
        session.trajectory.clear()
        session.trajectory.append(result.pose)
        return self._result(name, -1, result)

    def _update(self, msg: Message) -> bytes:
        session = self._session(msg["session"])
        self._check_ranges(msg["ranges"])
        if msg["seq"] <= session.seq:
            raise RequestError(
                f"stale update seq {msg['seq']} for session '{msg['session']}' (last {session.seq})"
            )
        result = session.filter.update(msg["odometry"], msg["ranges"])
        session.seq, session.last_used = msg["seq"], self.clock()
        session.updates += 1
        session.trajectory.append(result.pose)
        if result.processed:
            self.processed += 1
            self._processed_at.append(self.clock())
        return self._result(msg["session"], msg["seq"], result)

    def _close(self, msg: Message) -> bytes:
        if self.sessions.pop(msg["session"], None) is None:
            raise RequestError(f"unknown session '{msg['session']}'")
        return encode("ok", detail=f"closed {msg['session']}")

    def _map(self, msg: Message) -> bytes:
        session = self._session(msg["session"])
        f = session.filter
        i = f.best_index()
        return encode(
            "slam.map_reply",
            session=msg["session"],
            hits=f.hits[i],
            visits=f.visits[i],
            origin=np.array(f.spec.origin),
            resolution=f.spec.resolution,
            occupied_threshold=f.cfg.occupied_threshold,
            pose=f.poses[i],
            trajectory=np.array(session.trajectory, dtype=np.float64).reshape(-1, 3),
        )

    def _stats(self, msg: Message) -> bytes:
        return encode("slam.stats_reply", stats=self.stats())

    # -- helpers ------------------------------------------------------------------

    def stats(self, window: float = 10.0) -> dict:
        """Counters since start; rates and latencies over the last ``window`` s."""
        now = self.clock()
        recent = np.array([s for t, s in self._latency if now - t < window])
        processed = sum(1 for t in self._processed_at if now - t < window)
        ms = 1000 * recent if len(recent) else np.zeros(1)
        return {
            "service_id": self.cfg.service_id,
            "sessions": len(self.sessions),
            "session_names": sorted(self.sessions)[:32],
            "served": self.served,
            "rejected": self.rejected,
            "expired": self.expired,
            "processed_updates": self.processed,
            "requests_per_s": round(len(recent) / window, 2),
            "updates_per_s": round(processed / window, 2),
            "latency_ms_mean": round(float(ms.mean()), 3),
            "latency_ms_p50": round(float(np.percentile(ms, 50)), 3),
            "latency_ms_p99": round(float(np.percentile(ms, 99)), 3),
        }

    def _session(self, name: str) -> Session:
        session = self.sessions.get(name)
        if session is None:
            raise RequestError(
                f"unknown session '{name}' (never opened, closed, or freed after "
                f"{self.cfg.idle_timeout:.0f} s idle): open it again"
            )
        return session

    def _check_ranges(self, ranges: np.ndarray) -> None:
        beams = self.cfg.rbpf.beams
        if ranges.shape != (beams,):
            raise RequestError(f"ranges must have {beams} beams, got shape {ranges.shape}")
        if (ranges < 0).any():
            raise RequestError("ranges must be >= 0")

    def _result(self, name: str, seq: int, r) -> bytes:
        return encode(
            "slam.result",
            session=name,
            seq=seq,
            pose=r.pose,
            completeness=r.completeness,
            entropy=r.entropy,
            neff=r.neff,
            processed=r.processed,
            resampled=r.resampled,
            seconds=r.seconds,
        )
