"""The remote SLAM pose source: the env's PoseSource over Zenoh.

Finds the live SLAM services by their liveliness tokens and picks one by
rendezvous hashing of the actor id, so actors spread over services and each
keeps its own while the set of services is stable.
"""

from __future__ import annotations

import contextlib
import hashlib
import time
import uuid

import numpy as np
import zenoh

from common import keys
from common.codec import CodecError, decode, encode
from common.interfaces import PoseEstimate, PoseSource
from common.occupancy import OccupancyGrid
from slam_service.rbpf import map_spec_for


class SlamServiceError(RuntimeError):
    """The SLAM service refused a request or did not answer."""


def pick_service(actor_id: str, service_ids: list[str]) -> str:
    """Rendezvous (highest random weight) hashing: stable and balanced."""
    if not service_ids:
        raise SlamServiceError("no SLAM service is alive in this namespace")

    def weight(sid: str) -> int:
        return int.from_bytes(hashlib.blake2b(f"{actor_id}/{sid}".encode(), digest_size=8).digest())

    return max(sorted(service_ids), key=weight)


def live_services(session: zenoh.Session, namespace: str, timeout: float = 2.0) -> list[str]:
    found = []
    for reply in session.liveliness().get(keys.alive_pattern(namespace, "slam"), timeout=timeout):
        if reply.ok is not None:
            found.append(keys.parse_alive(reply.ok.key_expr)[1])
    return sorted(set(found))


class SlamClient:
    """Request/reply with one SLAM service."""

    def __init__(self, session: zenoh.Session, namespace: str, service_id: str,
                 timeout: float = 10.0) -> None:  # fmt: skip
        self.session, self.namespace, self.service_id = session, namespace, service_id
        self.key = keys.slam_rpc(namespace, service_id)
        self.timeout = timeout
        self.round_trips: list[float] = []

    def request(self, kind: str, expect: str, timeout: float | None = None, **fields):
        payload = encode(kind, **fields)
        timeout = self.timeout if timeout is None else timeout
        t0 = time.perf_counter()
        replies = list(self.session.get(self.key, payload=payload, timeout=timeout))
        self.round_trips.append(time.perf_counter() - t0)
        if not replies:
            raise SlamServiceError(
                f"SLAM service '{self.service_id}' did not answer {kind} within {timeout} s"
            )
        reply = replies[0]
        if reply.ok is None:
            try:
                reason = decode(reply.err.payload, expect="error")["reason"]
            except CodecError:  # zenoh's own error (a timeout, no route), not the service's
                reason = reply.err.payload.to_bytes().decode("utf-8", "replace")[:500]
                raise SlamServiceError(
                    f"SLAM service '{self.service_id}' did not answer {kind} ({reason})"
                ) from None
            raise SlamServiceError(f"SLAM service '{self.service_id}' refused {kind}: {reason}")
        return decode(reply.ok.payload, expect=expect)


class RemoteSlamPoseSource(PoseSource):
    """PoseSource backed by a SLAM service session (one per actor)."""

    def __init__(self, session: zenoh.Session, namespace: str, actor_id: str,
                 service_id: str | None = None, timeout: float = 30.0, map_margin: float = 1.0,
                 discover_timeout: float = 10.0) -> None:  # fmt: skip
        self.actor_id = actor_id
        self.session_name = f"{keys.check_id(actor_id, 'actor id')}-{uuid.uuid4().hex[:8]}"
        if service_id is None:
            deadline = time.monotonic() + discover_timeout
            services = live_services(session, namespace)
            while not services and time.monotonic() < deadline:
                time.sleep(0.2)
                services = live_services(session, namespace)
            service_id = pick_service(actor_id, services)
        self.client = SlamClient(session, namespace, service_id, timeout)
        self.map_margin = map_margin
        self.seq = 0
        self._open = False
        self._episode = 0

    def reset(self, world, start_index, initial_pose, odometry, ranges) -> PoseEstimate:
        spec = map_spec_for(world, self.map_margin, start_index)
        self._episode += 1
        reply = self.client.request(
            "slam.open", "slam.result", timeout=max(self.client.timeout, 120.0),
            session=self.session_name, initial_pose=np.asarray(initial_pose, np.float64),
            odometry=np.asarray(odometry, np.float64), ranges=np.asarray(ranges, np.float32),
            shape=np.array(spec.shape, np.int64), resolution=spec.resolution,
            origin=np.array(spec.origin), complete_cells=spec.complete_cells,
            seed=self._episode,
        )  # fmt: skip
        self._open = True
        self.seq = 0
        return self._estimate(reply)

    def update(self, odometry: np.ndarray, ranges: np.ndarray) -> PoseEstimate:
        self.seq += 1
        reply = self.client.request(
            "slam.update", "slam.result", session=self.session_name, seq=self.seq,
            odometry=np.asarray(odometry, np.float64), ranges=np.asarray(ranges, np.float32),
        )  # fmt: skip
        return self._estimate(reply)

    def map(self) -> OccupancyGrid:
        reply = self.client.request("slam.map", "slam.map_reply", session=self.session_name)
        hits = reply["hits"]
        grid = OccupancyGrid(hits.shape, reply["resolution"], tuple(reply["origin"]),
                             occupied_threshold=reply["occupied_threshold"])  # fmt: skip
        grid.hits[:] = hits
        grid.visits[:] = reply["visits"]
        grid.recompute_stats()
        return grid

    def close(self) -> None:
        if self._open:
            # The service may be gone already; then its idle timeout frees the session.
            with contextlib.suppress(SlamServiceError):
                self.client.request("slam.close", "ok", session=self.session_name)
            self._open = False

    @staticmethod
    def _estimate(reply) -> PoseEstimate:
        return PoseEstimate(
            pose=reply["pose"],
            completeness=reply["completeness"],
            entropy=reply["entropy"],
            processed=reply["processed"],
            neff=reply["neff"],
            seconds=reply["seconds"],
        )
