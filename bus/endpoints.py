"""Typed bus endpoints over one zenoh session: checked subscriptions, publishers, latched values.

- ``Inbox``: a subscriber that decodes with the codec (in zenoh's callback, or on its own thread
  from a ring channel), counts and logs rejects (the log line names key, schema and field) and
  hands good messages to its handler; the handler never sees bad data, nor a sensor frame older
  than one it saw (``FrameOrder``).
- ``Outbox``: a publisher tagging payloads with the schema's encoding.
- ``Latched``: a publisher that also answers gets on its key with the current value, so a process
  that starts late (or restarts) fetches it at once; ``LatchedInbox`` subscribes and then asks
  for the current value, repeating the ask (backing off to every 2 s) until one arrives.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any, Generic, TypeVar

import zenoh

from bus.profile import thread_ns, wall_ns
from bus.worker import Counters, Worker
from schemas._base import BusMessage
from schemas.codec import BusDecodeError, decode, encode, encoding_for
from schemas.messages import LatchedSpec, SensorFrame
from schemas.robot import RobotSpec

log = logging.getLogger("rmae.runtime")
M = TypeVar("M", bound=BusMessage)
SpecGetter = Callable[[], RobotSpec | None]


def needs_spec(cls: type[BusMessage]) -> bool:
    """Whether ``cls`` has robot-bound checks (then it is refused until the spec is known).

    The spec message itself is how the spec becomes known, so it never waits for one."""
    return cls is not LatchedSpec and cls.check is not BusMessage.check


def sample_parts(sample: zenoh.Sample) -> tuple[str, bytes, str]:
    return str(sample.key_expr), sample.payload.to_bytes(), str(sample.encoding)


def log_reject(err: BusDecodeError, count: int) -> None:
    # the first few of a kind in full, then one line per 100 so a flood cannot fill the log
    if count <= 5 or count % 100 == 0:
        log.warning("%s (reject #%d of this kind)", err, count)


class Checked(Generic[M]):
    """Decodes payloads of one class for one service, counting and logging rejects."""

    def __init__(self, cls: type[M], counters: Counters, spec: SpecGetter) -> None:
        self.cls = cls
        self._counters = counters
        self.spec = spec
        self.needs_spec = needs_spec(cls)

    def __call__(self, key: str, payload: bytes, encoding: str | None) -> M | None:
        self._counters.count_in()
        spec = self.spec()
        topic = key.rsplit("/", 1)[-1]
        if spec is None and self.needs_spec:
            err = BusDecodeError(
                key, self.cls.SCHEMA, "<spec>", "no_spec: robot spec not known yet"
            )
            log_reject(err, self._counters.reject(f"{topic}:no_spec"))
            return None
        try:
            return decode(payload, self.cls, key=key, spec=spec, encoding=encoding)
        except BusDecodeError as err:
            log_reject(err, self._counters.reject(f"{topic}:{err.kind}"))
            return None


SILENT_RUN_S = 2.0  # a gateway run that sent nothing for this long has ended


class FrameOrder:
    """Sensor frames of one gateway run (one ``epoch_ns``) come with growing seq numbers.

    A frame of an earlier run, or of this run but no newer than the last one taken, is a stale
    or replayed copy: refused as ``stale``. A later epoch is a restarted gateway, whose count
    starts anew. Once the run being followed has been silent for ``SILENT_RUN_S``, a frame of
    any other run starts a new one: a gateway restarted after its clock was set back is not
    refused for good, and a run that sent one frame and stopped (a forged epoch far ahead, from
    a process holding the gateway's credentials) shuts the real one out for that long at most.
    No clock is compared across machines."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._lock = threading.Lock()
        self._clock = clock
        self._last: tuple[int, int] | None = None  # (epoch_ns, seq) of the newest frame taken
        self._at = 0.0  # when it was taken (clock)

    def admit(self, frame: SensorFrame) -> str | None:
        """None if ``frame`` is to be taken (it is then the newest), else why it is refused."""
        at, now = (frame.epoch_ns, frame.seq), self._clock()
        with self._lock:
            last = self._last
            ended = last is not None and at[0] != last[0] and now - self._at > SILENT_RUN_S
            if last is not None and not ended and at <= last:
                return "stale"
            self._last, self._at = at, now
            return None


def _counting_seq(
    handler: Callable[[Any], None], counters: Counters, count_gaps: bool
) -> Callable[[Any], None]:
    def run(frame: SensorFrame) -> None:
        last = counters.last_seq
        handler(frame)
        counters.last_seq = frame.seq
        # a ring channel drops the oldest frames unseen: the seq numbers they skipped say how many
        if count_gaps and last is not None and frame.seq > last + 1:
            counters.drop(frame.seq - last - 1)

    return run


RX_MODES = ("ring", "callback")


class Inbox(Generic[M]):
    """A checked subscription; ``handler(msg)`` runs on this inbox's own thread.

    ``rx`` says how samples reach it:
    - ``callback``: zenoh's callback decodes each sample and queues it to a ``Worker`` thread;
    - ``ring``: zenoh keeps the newest ``capacity`` samples in a ring channel (the oldest are
      dropped), and this inbox's reader thread takes them, decodes and handles them in turn.
      One Python thread wakes per sample instead of two (zenoh's callback thread, then the
      worker): less CPU and one hand-over less on the frame path. Dropped sensor frames are
      counted from the gaps in their seq numbers.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        cls: type[M],
        handler: Callable[[M], None],
        counters: Counters,
        spec: SpecGetter,
        capacity: int = 256,
        rx: str = "callback",
    ) -> None:
        if rx not in RX_MODES:
            raise ValueError(f"rx must be one of {RX_MODES}, got {rx!r}")
        self.key = key
        self._topic = key.rsplit("/", 1)[-1]
        self._legs = counters.legs
        self._check = Checked(cls, counters, spec)
        self._counters = counters
        self._order = FrameOrder() if cls is SensorFrame else None
        ring = rx == "ring"
        if cls is SensorFrame:  # the status reports the latest sensor frame handled
            handler = _counting_seq(handler, counters, count_gaps=ring)
        self.worker = Worker(key, handler, counters, capacity, thread=not ring)
        self._reader: threading.Thread | None = None
        self._sub: zenoh.Subscriber[Any]
        if ring:
            self._sub = session.declare_subscriber(key, zenoh.handlers.RingChannel(capacity))
            self._reader = threading.Thread(
                target=self._read, args=(self._sub.handler,), name=f"rmae-rx-{key}", daemon=True
            )
            self._reader.start()
        else:
            self._sub = session.declare_subscriber(key, self._on_sample)

    def _read(self, channel: Any) -> None:
        while True:
            try:
                sample = channel.recv()
            except Exception:  # the subscription was undeclared or the session closed
                return
            self._on_sample(sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        t_rx, c0 = wall_ns(), thread_ns()
        parts = sample_parts(sample)
        c1 = thread_ns()
        msg = self._check(*parts)
        if msg is not None and self._order is not None:
            why = self._order.admit(msg)  # type: ignore[arg-type]
            if why is not None:
                self._refuse(msg, why)
                msg = None
        c2 = thread_ns()
        legs, topic = self._legs, self._topic
        inline = self._reader is not None
        if msg is not None:
            legs.stamp(topic, "rx", msg, t_rx)
            if not inline:
                self.worker.put(msg)  # to the worker's queue
        legs.book(f"{topic}:decode", c2 - c1)
        legs.book(f"{topic}:receive", c1 - c0 + thread_ns() - c2)
        if msg is not None and inline:
            self.worker.put(msg)  # no thread of its own: handled here, no hand-over

    def _refuse(self, frame: Any, why: str) -> None:
        err = BusDecodeError(
            self.key, SensorFrame.SCHEMA, "seq", f"{why}: epoch {frame.epoch_ns}, seq {frame.seq}"
        )
        log_reject(err, self._counters.reject(f"{self._topic}:{why}"))

    def close(self) -> None:
        self._sub.undeclare()  # type: ignore[no-untyped-call]
        self.worker.stop()
        reader = self._reader
        if reader is not None and threading.current_thread() is not reader:
            reader.join(2.0)


class Outbox(Generic[M]):
    """A publisher of one message class on one key."""

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        cls: type[M],
        counters: Counters,
        congestion: zenoh.CongestionControl = zenoh.CongestionControl.BLOCK,
    ) -> None:
        self.key = key
        self._topic = key.rsplit("/", 1)[-1]
        self.cls = cls
        self.encoding = encoding_for(cls)
        self._counters = counters
        self._pub = session.declare_publisher(
            key, encoding=zenoh.Encoding(self.encoding), congestion_control=congestion
        )

    def put(self, msg: M) -> None:
        if not isinstance(msg, self.cls):
            raise TypeError(f"{self.key} carries {self.cls.__name__}, not {type(msg).__name__}")
        legs = self._counters.legs
        legs.stamp(self._topic, "send", msg)
        c0 = thread_ns()
        self._pub.put(encode(msg))
        legs.book(f"{self._topic}:send", thread_ns() - c0)
        self._counters.count_out()

    def matching(self) -> bool:
        # the stub says bool; at run time it is an object whose .matching is the bool
        return bool(self._pub.matching_status.matching)  # type: ignore[attr-defined]

    def close(self) -> None:
        self._pub.undeclare()  # type: ignore[no-untyped-call]


class Latched(Outbox[M]):
    """A publisher whose current value also answers gets on its key (late joiners)."""

    def __init__(self, session: zenoh.Session, key: str, cls: type[M], counters: Counters) -> None:
        super().__init__(session, key, cls, counters)
        self._lock = threading.Lock()
        self._payload: bytes | None = None
        self.value: M | None = None
        self._queryable = session.declare_queryable(key, self._on_query, complete=True)

    def put(self, msg: M) -> None:
        payload = encode(msg)
        with self._lock:
            self._payload, self.value = payload, msg
        super().put(msg)

    def _on_query(self, query: zenoh.Query) -> None:
        with query:
            with self._lock:
                payload = self._payload
            if payload is not None:
                query.reply(self.key, payload, encoding=zenoh.Encoding(self.encoding))

    def close(self) -> None:
        self._queryable.undeclare()  # type: ignore[no-untyped-call]
        super().close()


class LatchedInbox(Inbox[M]):
    """Subscribes to a latched key, then asks for its current value until one arrives.

    An exact repeat of the value delivered last (the get reply of a value that a put already
    brought) is skipped. Versions are not judged here: a service's core holds the one guard
    against an older version (``bus.core.ServiceCore``).
    """

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        cls: type[M],
        handler: Callable[[M], None],
        counters: Counters,
        spec: SpecGetter,
        retry_s: float = 0.3,
        get_timeout_s: float = 1.0,
    ) -> None:
        self._last: M | None = None
        self._have = threading.Event()
        self._closed = threading.Event()
        self._vlock = threading.Lock()
        self._user = handler
        super().__init__(session, key, cls, self._deliver, counters, spec, capacity=16)
        self._session = session
        self._retry_s, self._get_timeout_s = retry_s, get_timeout_s
        self._fetcher = threading.Thread(target=self._fetch, name=f"rmae-get-{key}", daemon=True)
        self._fetcher.start()

    def _deliver(self, msg: M) -> None:
        with self._vlock:
            if msg == self._last:
                return
            self._last = msg
        self._user(msg)
        self._have.set()  # after the handler: a waiter then finds the value stored

    def _fetch(self) -> None:
        # a robot-bound value would only be refused before the spec is known: wait for it
        while self._check.needs_spec and self._check.spec() is None:
            if self._closed.wait(0.02):
                return
        delay = self._retry_s
        while not self._have.is_set() and not self._closed.is_set():
            try:
                replies = self._session.get(self.key, timeout=self._get_timeout_s)
                for reply in replies:
                    if reply.ok is not None:
                        msg = self._check(*sample_parts(reply.ok))
                        if msg is not None:
                            self.worker.put(msg)
            except Exception as exc:  # the session closing under us ends the loop
                if self._closed.is_set():
                    return
                log.debug("get %s failed: %r", self.key, exc)
            if self._have.wait(delay):
                return
            # nobody holds a value yet: a later publisher's put reaches us directly anyway,
            # so ask less and less often (0.3 s, 0.6 s, ... 2 s)
            delay = min(2.0, delay * 2)

    def wait(self, timeout_s: float) -> bool:
        """Block until a value has been delivered."""
        return self._have.wait(timeout_s)

    def close(self) -> None:
        self._closed.set()
        super().close()


def reply_with(query: zenoh.Query, key: str, msg: BusMessage) -> None:
    query.reply(key, encode(msg), encoding=zenoh.Encoding(encoding_for(type(msg))))


def first_ok(replies: Any) -> zenoh.Sample | None:
    for reply in replies:
        sample: zenoh.Sample | None = reply.ok
        if sample is not None:
            return sample
    return None
