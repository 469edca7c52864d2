"""The remote SLAM pose source: the env's PoseSource over Zenoh.

Finds the live SLAM services by their liveliness tokens and picks one by
rendezvous hashing of the actor id, so actors spread over services and each
keeps its own while the set of services is stable.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import time
import uuid

import numpy as np
import zenoh

from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import CodecError, decode, encode
from curiosity_mapper.common.interfaces import PoseEstimate, PoseSource, PoseSourceLost
from curiosity_mapper.common.occupancy import OccupancyGrid
from curiosity_mapper.slam_service.rbpf import map_spec_for

log = logging.getLogger("slam_client")


class SlamServiceError(RuntimeError):
    """The SLAM service refused a request or did not answer."""


class SlamSessionLost(SlamServiceError, PoseSourceLost):
    """The service is gone or no longer knows the session (e.g. it restarted)."""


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
            found.append(keys.parse_alive(namespace, str(reply.ok.key_expr))[1])
    return sorted(set(found))


class SlamClient:
    """Request/reply with one SLAM service."""

    def __init__(
        self, session: zenoh.Session, namespace: str, service_id: str, timeout: float = 10.0
    ) -> None:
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
            raise SlamSessionLost(
                f"SLAM service '{self.service_id}' did not answer {kind} within {timeout} s"
            )
        reply = replies[0]
        if reply.ok is None:
            try:
                reason = decode(reply.err.payload, expect="error")["reason"]
            except CodecError:  # zenoh's own error (a timeout, no route), not the service's
                reason = reply.err.payload.to_bytes().decode("utf-8", "replace")[:500]
                raise SlamSessionLost(
                    f"SLAM service '{self.service_id}' did not answer {kind} ({reason})"
                ) from None
            error = SlamSessionLost if reason.startswith("unknown session") else SlamServiceError
            raise error(f"SLAM service '{self.service_id}' refused {kind}: {reason}")
        return decode(reply.ok.payload, expect=expect)


class RemoteSlamPoseSource(PoseSource):
    """PoseSource backed by a SLAM service session (one per actor)."""

    def __init__(
        self,
        session: zenoh.Session,
        namespace: str,
        actor_id: str,
        service_id: str | None = None,
        timeout: float = 30.0,
        map_margin: float = 1.0,
        discover_timeout: float = 10.0,
        reopen_timeout: float = 300.0,
    ) -> None:
        self.actor_id = actor_id
        self.session_name = f"{keys.check_id(actor_id, 'actor id')}-{uuid.uuid4().hex[:8]}"
        self.session, self.namespace, self.fixed_service = session, namespace, service_id
        self.discover_timeout, self.reopen_timeout = discover_timeout, reopen_timeout
        self.client = SlamClient(session, namespace, service_id or self._discover(), timeout)
        self.lost = 0  # sessions lost to a dead or restarted service
        self.map_margin = map_margin
        self.seq = 0
        self._open = False
        self._episode = 0

    def _discover(self) -> str:
        deadline = time.monotonic() + self.discover_timeout
        services = live_services(self.session, self.namespace)
        while not services and time.monotonic() < deadline:
            time.sleep(0.2)
            services = live_services(self.session, self.namespace)
        return pick_service(self.actor_id, services)

    def reset(self, world, start_index, initial_pose, odometry, ranges, seed=None) -> PoseEstimate:
        spec = map_spec_for(world, self.map_margin, start_index)
        self._episode += 1
        fields = dict(
            session=self.session_name,
            initial_pose=np.asarray(initial_pose, np.float64),
            odometry=np.asarray(odometry, np.float64),
            ranges=np.asarray(ranges, np.float32),
            shape=np.array(spec.shape, np.int64),
            resolution=spec.resolution,
            origin=np.array(spec.origin),
            complete_cells=spec.complete_cells,
            seed=self._episode if seed is None else seed,
        )
        deadline = time.monotonic() + self.reopen_timeout
        while True:
            try:
                wait = max(self.client.timeout, 120.0)
                reply = self.client.request("slam.open", "slam.result", timeout=wait, **fields)
                break
            except SlamSessionLost as exc:
                if time.monotonic() > deadline:
                    raise
                # The service is gone: wait for one (it or another) to come up.
                log.warning("%s: %s; looking for a live SLAM service", self.actor_id, exc)
                time.sleep(1.0)
                try:
                    service = self.fixed_service or self._discover()
                except SlamServiceError:
                    continue  # none alive yet
                self.client = SlamClient(self.session, self.namespace, service, self.client.timeout)
        self._open = True
        self.seq = 0
        return self._estimate(reply)

    def update(self, odometry: np.ndarray, ranges: np.ndarray) -> PoseEstimate:
        self.seq += 1
        try:
            reply = self.client.request(
                "slam.update",
                "slam.result",
                session=self.session_name,
                seq=self.seq,
                odometry=np.asarray(odometry, np.float64),
                ranges=np.asarray(ranges, np.float32),
            )
        except SlamSessionLost as exc:
            self.lost += 1
            self._open = False
            log.error(
                "%s: SLAM session lost (%s); the episode ends here and the next one "
                "opens a new session",
                self.actor_id,
                exc,
            )
            raise
        return self._estimate(reply)

    def map(self) -> OccupancyGrid:
        reply = self.client.request("slam.map", "slam.map_reply", session=self.session_name)
        hits = reply["hits"]
        grid = OccupancyGrid(
            hits.shape,
            reply["resolution"],
            tuple(reply["origin"]),
            occupied_threshold=reply["occupied_threshold"],
        )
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
