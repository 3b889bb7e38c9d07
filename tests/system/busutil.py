"""Helpers of the shell tests: a service on a loopback router, the spec served, bad payloads.

Each service folder's shell test starts its service in a thread against a Python router, serves
the robot description the way the gateway does (latched), and checks what the service answers.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import msgpack
import zenoh

from bus import Counters, Latched, RequestError, build_config, request
from bus.model_codec import encode_model
from bus.router import free_tcp_endpoint, router
from rmae.model import RmaeModel
from schemas import codec, keys
from schemas.messages import (
    AnomalyReport,
    JointTarget,
    LatchedSpec,
    LengthCommand,
    ModelUpdate,
    RuptureState,
    SensorFrame,
    Status,
)
from schemas.robot import RobotSpec


@contextlib.contextmanager
def bus() -> Iterator[tuple[str, zenoh.Session]]:
    """A router on a free loopback port and a client session on it."""
    ep = free_tcp_endpoint()
    with router([ep]), zenoh.open(build_config(connect=[ep])) as session:
        yield ep, session


def serve_spec(session: zenoh.Session, spec: RobotSpec) -> Latched[LatchedSpec]:
    latched: Latched[LatchedSpec] = Latched(session, keys.spec(spec.name), LatchedSpec, Counters())
    latched.put(LatchedSpec(spec=spec))
    return latched


@contextlib.contextmanager
def running(service: Any) -> Iterator[Any]:
    """``service.run()`` in a thread until it answers its status; stopped afterwards."""
    t = threading.Thread(target=service.run, daemon=True)
    t.start()
    assert wait(lambda: service.session is not None and status_of(service) is not None, 30.0)
    try:
        yield service
    finally:
        service.stop()
        t.join(10.0)


def status_of(service: Any) -> Status | None:
    try:
        return service.status()
    except Exception:
        return None


def get_status(session: zenoh.Session, robot: str, name: str) -> Status:
    return request(session, keys.status(robot, name), None, Status, timeout_s=2.0)


def wait(pred: Callable[[], Any], timeout_s: float = 5.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            if pred():
                return True
        except Exception:
            pass
        time.sleep(0.01)
    return False


def put(session: zenoh.Session, key: str, msg_or_bytes: Any, cls: type | None = None) -> None:
    if isinstance(msg_or_bytes, bytes):
        assert cls is not None
        payload, enc = msg_or_bytes, codec.encoding_for(cls)
    else:
        payload, enc = codec.encode(msg_or_bytes), codec.encoding_for(type(msg_or_bytes))
    session.put(key, payload, encoding=zenoh.Encoding(enc))


def put_until(
    session: zenoh.Session,
    key: str,
    msg: Any,
    seen: Callable[[], Any],
    timeout_s: float = 20.0,
    cls: type | None = None,
) -> bool:
    """Put ``msg`` again and again until ``seen()``: the first puts may precede the subscriber.
    ``cls`` names the schema when ``msg`` is raw bytes."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        put(session, key, msg, cls)
        if wait(seen, 0.2):
            return True
    return False


class Collector:
    """Every valid message on one key."""

    def __init__(self, session: zenoh.Session, key: str, cls: type) -> None:
        self.got: list[Any] = []
        self._sub = session.declare_subscriber(key, self._on)
        self._cls = cls

    def _on(self, sample: zenoh.Sample) -> None:
        self.got.append(codec.decode(sample.payload.to_bytes(), self._cls, key="collector"))


# --------------------------------------------------------------------- valid and bad messages


def frame(
    spec: RobotSpec, seq: int, theta: float = 1.2, f: float = 30.0, l: float = 0.0
) -> SensorFrame:
    return SensorFrame(
        robot=spec.name,
        seq=seq,
        t_ns=seq * 10_000_000,
        theta_rad=[theta] * spec.D,
        tension_n=[f] * spec.M,
        length_mm=[l] * spec.M,
        source="sim",
    )


def model_update(spec: RobotSpec, version: int, seed: int = 0) -> ModelUpdate:
    m = RmaeModel.new(spec.name, spec.D, spec.M, seed=seed)
    m.version = version
    return encode_model(m, 0, "online")


def rupture(spec: RobotSpec, version: int, broken: int | None = None) -> RuptureState:
    states = ["intact"] * spec.M
    if broken is not None:
        states[spec.muscle_index(broken)] = "a"
    return RuptureState(
        version=version,
        t_ns=0,
        r=[0 if s == "a" else 1 for s in states],
        states=states,
        offsets_mm=[0.0] * spec.M,
    )


def examples(spec: RobotSpec) -> dict[type, Any]:
    return {
        SensorFrame: frame(spec, 1),
        JointTarget: JointTarget(seq=1, t_ns=0, theta_ref_rad=[1.0] * spec.D),
        LengthCommand: LengthCommand(
            seq=1, answers_seq=1, t_ns=0, l_ref_mm=[0.0] * spec.M, source="controller"
        ),
        AnomalyReport: AnomalyReport(
            answers_seq=1, t_ns=0, d=[0.0] * spec.M, flagged=[], threshold=30.0
        ),
        RuptureState: rupture(spec, 5),
        ModelUpdate: model_update(spec, 5),
    }


def bad_payloads(spec: RobotSpec, cls: type) -> dict[str, bytes]:
    """Garbage, a missing field, a mis-shaped list and a NaN, built from a valid example."""
    good = examples(spec)[cls].model_dump(mode="python")
    out = {"garbage": b"\xc1\x00not msgpack", "missing": msgpack.packb({"seq": 1})}
    lists = [k for k, v in good.items() if isinstance(v, list) and v and isinstance(v[0], float)]
    ints = [k for k, v in good.items() if isinstance(v, list) and v and isinstance(v[0], int)]
    key = (lists or ints)[0]
    out["shape"] = msgpack.packb({**good, key: list(good[key]) + list(good[key])})
    if lists:
        out["nan"] = msgpack.packb({**good, key: [math.nan] + list(good[key])[1:]})
    else:
        out["nan"] = msgpack.packb({**good, "t_ns": math.nan})
    return out


def reject_all_bad(
    session: zenoh.Session, spec: RobotSpec, service: str, topics: dict[str, type]
) -> bool:
    """Puts every bad payload of each ``topic: message class``; True once the service's status
    counts each of them as a reject on that topic."""
    return all(_rejected(session, spec, service, topic, cls) for topic, cls in topics.items())


def _rejected(session: zenoh.Session, spec: RobotSpec, service: str, topic: str, cls: type) -> bool:
    """A subscription declared a moment ago may not have reached the router yet, and a put then
    meets no subscriber: the topic's first bad payload is repeated until it is counted."""

    def counted() -> int:
        return rejects_on(session, spec.name, service, topic)

    key = keys.topic(spec.name, topic)
    first, *rest = bad_payloads(spec, cls).values()
    before = counted()
    if not put_until(session, key, first, lambda: counted() > before, 10.0, cls):
        return False
    start = counted()
    for payload in rest:
        put(session, key, payload, cls)
    return wait(lambda: counted() >= start + len(rest))


def rejects_on(
    session: zenoh.Session, robot: str, service: str, topic: str, timeout_s: float = 10.0
) -> int:
    """How many payloads on ``topic`` the service's status counts as rejected (asked until the
    status answers: under load one request may time out)."""
    end = time.monotonic() + timeout_s
    while True:
        try:
            rejects = get_status(session, robot, service).rejects
        except RequestError:
            if time.monotonic() > end:
                raise
            continue
        return sum(n for k, n in rejects.items() if k.split(":")[0] == topic)
