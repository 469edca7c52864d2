"""A ROS 2 node on Zenoh alone: what ``ros2 node list`` and ``ros2 topic echo`` see.

A :class:`Node` is one Zenoh client session of the router with an ``NN``
liveliness token; each publisher adds an ``MP`` token and stamps every sample
with the 33-byte attachment (its own GID, sequence 1, 2, 3 ...); each
subscription adds an ``MS`` token, decodes on Zenoh's thread and hands the
message to a callback that must not block. Bad input (a malformed payload, a
sample on the topic with another type or hash, a missing attachment) is
counted per kind and logged once; the node goes on. Time is ``/clock``'s once
one has arrived, the system clock before.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections import Counter
from collections.abc import Callable

import zenoh
import zenoh.ext

from curiosity_mapper.common.ros2 import graph, messages
from curiosity_mapper.common.ros2.graph import QoS
from curiosity_mapper.common.ros2.session import domain_id, open_client

CLOCK_QOS = graph.QoS(reliability=graph.BEST_EFFORT, depth=1)  # rclcpp's ClockQoS


class Publisher:
    """One ROS publisher: its token, its GID and the sequence of its samples."""

    def __init__(self, node: Node, topic: str, msgtype: str, qos: QoS) -> None:
        self.topic, self.msgtype, self.sequence = topic, msgtype, 0
        self.token = node.endpoint_token(graph.PUBLISHER, topic, msgtype, qos)
        self.gid = graph.gid(self.token)
        key = graph.data_key(node.domain, topic, msgtype)
        reliability = (
            zenoh.Reliability.RELIABLE if qos.reliability != graph.BEST_EFFORT
            else zenoh.Reliability.BEST_EFFORT
        )  # fmt: skip
        if qos.durability == graph.TRANSIENT_LOCAL:
            # rmw_zenoh's latched publisher: a cache of depth samples that late
            # subscribers query, found through publisher detection.
            self._pub = zenoh.ext.declare_advanced_publisher(
                node.session,
                key,
                cache=zenoh.ext.CacheConfig(max_samples=qos.depth),
                publisher_detection=True,
                sample_miss_detection=zenoh.ext.MissDetectionConfig(
                    heartbeat=None, sporadic_heartbeat=0.5
                ),
                reliability=reliability,
                congestion_control=zenoh.CongestionControl.DROP,
            )
        else:
            self._pub = node.session.declare_publisher(
                key, reliability=reliability, congestion_control=zenoh.CongestionControl.DROP
            )
        self._liveliness = node.session.liveliness().declare_token(self.token)

    def publish(self, msg) -> None:
        self.sequence += 1
        attachment = graph.encode_attachment(self.sequence, time.time_ns(), self.gid)
        self._pub.put(messages.serialize(msg), attachment=attachment)

    def close(self) -> None:
        self._pub.undeclare()
        self._liveliness.undeclare()


class Node:
    """A ROS 2 node: one session, its tokens, publishers and subscriptions."""

    def __init__(
        self,
        name: str,
        endpoint: str,
        domain: int | None = None,
        namespace: str = "/",
        use_clock: bool = True,
    ) -> None:
        self.name, self.namespace = name, namespace
        self.domain = domain_id() if domain is None else domain
        self.log = logging.getLogger(f"ros2.{name}")
        self.problems: Counter = Counter()
        self._ids = iter(range(1 << 62))
        self.node_id = next(self._ids)
        self._declared: list = []
        self._accepted: dict[str, set[str]] = {}  # topic -> data keys subscribed
        self._clock_ns: int | None = None
        self.session = open_client(endpoint)
        self.zid = str(self.session.zid())
        token = graph.node_token(self.domain, self.zid, self.node_id, name, namespace)
        self._declared.append(self.session.liveliness().declare_token(token))
        self.log.info("node /%s joined domain %d through %s", name, self.domain, endpoint)
        if use_clock:
            self.subscribe("/clock", messages.CLOCK, self._on_clock, CLOCK_QOS)

    # -- graph -------------------------------------------------------------------

    def endpoint_token(self, kind: str, topic: str, msgtype: str, qos: QoS) -> str:
        return graph.endpoint_token(
            self.domain, self.zid, self.node_id, next(self._ids), kind, self.name, topic,
            msgtype, qos, self.namespace,
        )  # fmt: skip

    def publisher(self, topic: str, msgtype: str, qos: QoS = graph.DEFAULT_QOS) -> Publisher:
        pub = Publisher(self, topic, msgtype, qos)
        self._declared.append(pub)
        return pub

    def subscribe(
        self, topic: str, msgtype: str, callback: Callable, qos: QoS = graph.DEFAULT_QOS
    ) -> None:
        """Call ``callback(msg)`` (on Zenoh's thread) for each good sample."""
        key = graph.data_key(self.domain, topic, msgtype)
        token = self.endpoint_token(graph.SUBSCRIPTION, topic, msgtype, qos)
        handler = self._handler(topic, msgtype, callback)
        if qos.durability == graph.TRANSIENT_LOCAL:
            # rmw_zenoh's transient-local subscription: ask late-found publishers' caches.
            sub = zenoh.ext.declare_advanced_subscriber(
                self.session,
                key,
                handler,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=qos.depth),
                recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True),
                subscriber_detection=True,
            )
        else:
            sub = self.session.declare_subscriber(key, handler)
        self._declared += [sub, self.session.liveliness().declare_token(token)]
        if topic not in self._accepted:  # samples on the topic with another type or hash
            self._accepted[topic] = set()
            watch = self.session.declare_subscriber(
                graph.topic_pattern(self.domain, topic), self._mismatch_handler(topic)
            )
            self._declared.append(watch)
        self._accepted[topic].add(key)

    def _handler(self, topic: str, msgtype: str, callback: Callable):
        def on_sample(sample) -> None:  # zenoh thread: decode, hand over, never raise
            att = sample.attachment
            if att is None:
                self.problem(f"{topic}: sample without attachment (accepted)")
            else:
                try:
                    graph.decode_attachment(att.to_bytes())
                except graph.GraphError as exc:
                    self.problem(f"{topic}: {exc} (accepted)")
            try:
                msg = messages.deserialize(sample.payload.to_bytes(), msgtype)
            except messages.MessageError as exc:
                self.problem(f"{topic}: {exc} (dropped)")
                return
            try:
                callback(msg)
            except Exception as exc:  # a bad message must not end the node
                self.problem(f"{topic}: {type(exc).__name__}: {exc} (dropped)")

        return on_sample

    def _mismatch_handler(self, topic: str):
        def on_sample(sample) -> None:
            key = str(sample.key_expr)
            if key not in self._accepted[topic]:
                type_name, type_hash = key.split("/")[-2:]
                self.problem(
                    f"{topic}: a sample of {type_name} {type_hash} does not match this node's "
                    "type or hash (ignored; a publisher of another ROS distribution?)"
                )

        return on_sample

    def problem(self, what: str) -> None:
        """Count one bad input; log each kind the first time it happens."""
        self.problems[what] += 1
        if self.problems[what] == 1:
            self.log.warning("%s (logged once; counted)", what)

    # -- time --------------------------------------------------------------------

    def _on_clock(self, msg) -> None:
        self._clock_ns = messages.nanoseconds(msg.clock)

    def now_ns(self) -> int:
        """``/clock``'s time once it has ticked, else the system clock's."""
        clock = self._clock_ns
        return time.time_ns() if clock is None else clock

    def close(self) -> None:
        for thing in reversed(self._declared):
            with contextlib.suppress(zenoh.ZError):
                thing.close() if isinstance(thing, Publisher) else thing.undeclare()
        self._declared.clear()
        if self.problems:
            self.log.info("bad input, by kind: %s", dict(self.problems))
        self.session.close()

    def __enter__(self) -> Node:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
