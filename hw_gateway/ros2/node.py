"""A ROS 2 node as rmw_zenoh puts it on Zenoh: tokens, keyed publishers and subscriptions.

One ``RosNode`` per Zenoh session (rmw_zenoh maps a ROS context to a session). Creating the node
declares its ``NN`` liveliness token; each publisher and subscription declares its ``MP``/``MS``
token and uses the topic's data key. Every published sample carries rmw_zenoh's attachment;
samples received without a valid one are dropped and counted, as rmw_zenoh drops them.
Ids are one counter per node starting at 0 (the node itself), as rmw_zenoh counts per context.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from hw_gateway.ros2.rmw import (
    ADMIN_SPACE,
    Attachment,
    Entity,
    EntityKind,
    Qos,
    RmwFormatError,
    fully_qualified,
    parse_token,
    topic_key,
)

log = logging.getLogger("hw_gateway.ros2.node")
# what ``create_publisher(topic, 10)`` gives an rclcpp node: reliable, volatile, keep last 10
DEPTH_10 = Qos(depth=10)


@dataclass(frozen=True)
class RosSample:
    """One received message: CDR payload, its attachment and when it arrived (monotonic ns)."""

    key: str
    payload: bytes
    attachment: Attachment
    received_ns: int


class LatestSample:
    """The newest sample of one topic, and a condition to wait for the next one."""

    def __init__(self) -> None:
        self.sample: RosSample | None = None
        self.count = 0
        self.cond = threading.Condition()

    def put(self, sample: RosSample) -> None:
        with self.cond:
            self.sample, self.count = sample, self.count + 1
            self.cond.notify_all()

    def snapshot(self) -> tuple[RosSample | None, int]:
        with self.cond:
            return self.sample, self.count

    def wait_beyond(self, count: int, timeout_s: float) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: self.count > count, timeout=timeout_s)

    def wait_until(self, accept: Callable[[RosSample], bool], timeout_s: float) -> bool:
        with self.cond:
            return self.cond.wait_for(
                lambda: self.sample is not None and accept(self.sample), timeout=timeout_s
            )


class RosPublisher:
    def __init__(self, session: zenoh.Session, entity: Entity, key: str) -> None:
        self.entity, self.key = entity, key
        self.gid = entity.gid()
        self._token = session.liveliness().declare_token(entity.token())
        self._pub = session.declare_publisher(key)
        self._seq = 0

    def publish(self, payload: bytes) -> int:
        """Put one CDR payload with a fresh attachment; returns its sequence number (from 1)."""
        self._seq += 1
        att = Attachment(self._seq, time.time_ns(), self.gid)
        self._pub.put(payload, attachment=att.encode())
        return self._seq

    @property
    def matched(self) -> bool:
        status = self._pub.matching_status  # an object whose truth is not the answer
        return bool(getattr(status, "matching", False))

    def close(self) -> None:
        self._pub.undeclare()  # type: ignore[no-untyped-call]
        self._token.undeclare()  # type: ignore[no-untyped-call]


class RosSubscription:
    def __init__(
        self,
        session: zenoh.Session,
        entity: Entity,
        key: str,
        callback: Callable[[RosSample], None],
    ) -> None:
        self.entity, self.key = entity, key
        self.dropped: Counter[str] = Counter()
        self._callback = callback
        self._token = session.liveliness().declare_token(entity.token())
        self._sub = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        now = time.monotonic_ns()
        raw = sample.attachment
        if raw is None:
            self.dropped["no_attachment"] += 1
            log.warning("%s: sample without attachment dropped", self.key)
            return
        try:
            att = Attachment.decode(raw.to_bytes())
        except RmwFormatError as exc:
            self.dropped["bad_attachment"] += 1
            log.warning("%s: %s", self.key, exc)
            return
        self._callback(RosSample(str(sample.key_expr), sample.payload.to_bytes(), att, now))

    def close(self) -> None:
        self._sub.undeclare()  # type: ignore[no-untyped-call]
        self._token.undeclare()  # type: ignore[no-untyped-call]


class RosNode:
    """A named node in a namespace of one ROS domain, on an open Zenoh session."""

    def __init__(
        self,
        session: zenoh.Session,
        name: str,
        namespace: str = "/",
        domain_id: int = 0,
        default_qos: Qos = DEPTH_10,
    ) -> None:
        self.session, self.name, self.namespace, self.domain_id = (
            session,
            name,
            namespace,
            domain_id,
        )
        self.zid = str(session.info.zid())
        self.default_qos = default_qos
        self._ids = iter(range(1, 1 << 31))
        self._lock = threading.Lock()
        self.entity = Entity(domain_id, self.zid, 0, 0, EntityKind.NODE, name, namespace)
        self._token = session.liveliness().declare_token(self.entity.token())
        self._children: list[RosPublisher | RosSubscription] = []
        self._closed = False

    def _endpoint(
        self, kind: EntityKind, topic: str, ros_type: str, qos: Qos
    ) -> tuple[Entity, str]:
        fq = fully_qualified(topic, self.namespace)
        with self._lock:
            eid = next(self._ids)
        ent = Entity(
            self.domain_id,
            self.zid,
            0,
            eid,
            kind,
            self.name,
            self.namespace,
            topic=fq,
            ros_type=ros_type,
            qos=qos,
        )
        return ent, topic_key(self.domain_id, fq, ros_type)

    def publisher(self, topic: str, ros_type: str, qos: Qos | None = None) -> RosPublisher:
        ent, key = self._endpoint(EntityKind.PUBLISHER, topic, ros_type, qos or self.default_qos)
        pub = RosPublisher(self.session, ent, key)
        self._children.append(pub)
        return pub

    def subscription(
        self,
        topic: str,
        ros_type: str,
        callback: Callable[[RosSample], None],
        qos: Qos | None = None,
    ) -> RosSubscription:
        ent, key = self._endpoint(EntityKind.SUBSCRIPTION, topic, ros_type, qos or self.default_qos)
        sub = RosSubscription(self.session, ent, key, callback)
        self._children.append(sub)
        return sub

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Undeclare everything, the node's token last; a second close does nothing."""
        if self._closed:
            return
        self._closed = True
        for child in reversed(self._children):
            child.close()
        self._children.clear()
        self._token.undeclare()  # type: ignore[no-untyped-call]


def ros_graph(session: zenoh.Session, domain_id: int = 0, timeout_s: float = 1.0) -> list[Entity]:
    """Every rmw_zenoh entity alive in ``domain_id``, as its liveliness token describes it."""
    tokens: set[str] = set()
    for reply in session.liveliness().get(f"{ADMIN_SPACE}/{domain_id}/**", timeout=timeout_s):
        if reply.ok is not None:
            tokens.add(str(reply.ok.key_expr))  # a session's own tokens may come twice
    out: list[Entity] = []
    for token in sorted(tokens):
        try:
            out.append(parse_token(token))
        except RmwFormatError as exc:
            log.warning("ignoring liveliness token: %s", exc)
    return out


def zenoh_config(
    mode: str = "client",
    connect: list[str] | None = None,
    listen: list[str] | None = None,
    connect_timeout_ms: int = 3000,
) -> zenoh.Config:
    """A Zenoh config for a ROS-side session: multicast scouting off, as rmw_zenoh has it."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps(list(connect or [])))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen or [])))
    if mode == "client":
        # wait a while for the router instead of failing at once when it starts after us
        conf.insert_json5("connect/timeout_ms", str(int(connect_timeout_ms)))
    return conf


def watch_departure(
    session: zenoh.Session, token: str, on_gone: Callable[[str], None]
) -> zenoh.Subscriber[None]:
    """Call ``on_gone(token)`` when that liveliness token is withdrawn (its owner left or died)."""

    def _on(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            on_gone(str(sample.key_expr))

    return session.liveliness().declare_subscriber(token, _on)
