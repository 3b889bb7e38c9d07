"""Fuzz at volume: bad payloads on every key the running system subscribes to or answers.

Per key, ``n`` payloads from an identity the router lets put (or ask) there, and ``n`` from
one it does not (the read-only ``inspect``); a client without credentials cannot connect at
all (``intruder``). The mix, in turn: random bytes; a valid message with 1–4 bytes changed;
the wrong schema (another message, tagged as itself or as this key's); the wrong robot (arm5's
sizes); NaN and inf in a number; huge sizes (a list of 200 000 numbers, 1.8 MB: one payload in
100, at most 20 per key and identity, which keeps 10^5 payloads per key from becoming tens of GB
on loopback); an old or replayed seq (an old frame, version or answered frame); time going
backwards (t_ns of plant start).
The first five are kept only when they fail to decode here as this key's message for this
robot: every one must be rejected by whoever receives it, and is counted there by reason. The
last two are well formed but stale: the gateway refuses such commands (``command:stale``),
every receiver of sensor frames refuses a frame no newer than the last one of its gateway run
(``sensors:stale``), a latched key's core ignores an older version (``stale_model``,
``stale_rupture``), a request key gets them as random bytes.

While the command key is fuzzed the controller is stopped, so that any command the gateway
applies in that time would be the fuzz's (``actuations``); the other keys are fuzzed with the
controller running, and their actuations are the gateway's applied commands from a source
other than the controller and the verifier.
"""

from __future__ import annotations

import collections
import logging
import random
import time
from collections import Counter
from typing import Any

import msgpack
import zenoh

from schemas import keys
from schemas._base import BusMessage
from schemas.codec import BusDecodeError, decode, encode, encoding_for
from schemas.messages import (
    AnomalyReport,
    AuthorityRequest,
    DetectorState,
    DetectorStateRequest,
    JointTarget,
    KeptRuptureRequest,
    LatchedSpec,
    LatestModelRequest,
    LearnerSamples,
    LearnerSamplesRequest,
    LengthCommand,
    MaintenanceRequest,
    ModelUpdate,
    RestoreRequest,
    RuptureState,
    SensorFrame,
    SetOffsetRequest,
    SimEffectRequest,
    SimRepairRequest,
    SimRuptureRequest,
    SnapshotListRequest,
    SnapshotRequest,
    VerifyRequest,
)
from schemas.robot import RobotSpec
from schemas.robots import load_robot

log = logging.getLogger("experiments.chaos")

KINDS = ("random", "mutated", "wrong_schema", "wrong_robot", "nan_inf", "old_seq", "time_back")
HUGE_EVERY, HUGE_MAX = 100, 20  # one payload in 100 is huge, at most 20 per key and identity
# topic -> (class, the identity allowed to put it)
TOPIC_KEYS: dict[str, tuple[type[BusMessage], str]] = {
    "sensors": (SensorFrame, "gateway"),
    "target": (JointTarget, "scenario"),
    "command": (LengthCommand, "controller"),
    "anomaly": (AnomalyReport, "detector"),
    "rupture": (RuptureState, "verifier"),
    "model": (ModelUpdate, "learner"),
    "detector": (DetectorState, "detector"),
    "samples": (LearnerSamples, "learner"),
    "spec": (LatchedSpec, "gateway"),
}
# service/op -> (request class or None for a status, the identity allowed to ask)
REQUEST_KEYS: dict[str, tuple[type[BusMessage] | None, str]] = {
    "gateway/authority": (AuthorityRequest, "verifier"),
    "gateway/set_offset": (SetOffsetRequest, "verifier"),
    "gateway/sim_rupture": (SimRuptureRequest, "scenario"),
    "gateway/sim_repair": (SimRepairRequest, "scenario"),
    "gateway/sim_effect": (SimEffectRequest, "scenario"),
    "model_store/latest": (LatestModelRequest, "learner"),
    "model_store/rupture": (KeptRuptureRequest, "verifier"),
    "model_store/detector_state": (DetectorStateRequest, "detector"),
    "model_store/learner_samples": (LearnerSamplesRequest, "learner"),
    "model_store/list": (SnapshotListRequest, "scenario"),
    "model_store/restore": (RestoreRequest, "scenario"),
    "model_store/snapshot": (SnapshotRequest, "scenario"),
    "learner/load_model": (ModelUpdate, "model_store"),
    "verifier/verify": (VerifyRequest, "operator"),
    "verifier/maintenance": (MaintenanceRequest, "scenario"),
    "verifier/repaired": (RestoreRequest, "model_store"),
    **{f"{s}/status": (None, "scenario") for s in ("controller", "estimator", "detector")},
}
KEY_NAMES = (*TOPIC_KEYS, *REQUEST_KEYS)
CHUNK = 1_000  # payloads made and sent at a time
HUGE = 200_000


class Payloads:
    """The payload mix for one key, built from a valid template of its message."""

    def __init__(self, cls: type[BusMessage] | None, template: BusMessage | None,
                 spec: RobotSpec, rng: random.Random, key: str) -> None:  # fmt: skip
        self.cls, self.template, self.spec, self.rng, self.key = cls, template, spec, rng, key
        self.other = load_robot("arm5")
        self.kinds: Counter[str] = Counter()

    def make(self, i: int) -> tuple[str, bytes, str]:
        """(kind, payload, encoding) of the ``i``-th payload."""
        kind = KINDS[i % len(KINDS)]
        if i % HUGE_EVERY == HUGE_EVERY - 1 and i < HUGE_EVERY * HUGE_MAX:
            kind = "huge"
        if self.template is None or self.cls is None:
            kind = "random"
        request = self.key.split("/")[2] == "svc"  # a request acts when valid: never stale ones
        if kind in ("old_seq", "time_back") and (request or not _has_time(self.template)):
            kind = "mutated"
        for _ in range(20):
            got = getattr(self, f"_{kind}")()
            # stale ones are well formed on purpose; huge ones fail their size check (a local
            # decode of 200 000 numbers per try would be the slowest part of the fuzz)
            unchecked = kind in ("old_seq", "time_back", "huge")
            if got is not None and (unchecked or not self._valid(*got)):
                self.kinds[kind] += 1
                return kind, *got
        while True:  # nothing of this kind would fail: random bytes that do
            got = self._random()
            if not self._valid(*got):
                self.kinds["random"] += 1
                return "random", *got

    def _valid(self, payload: bytes, encoding: str) -> bool:
        if self.cls is None:
            return False
        try:
            decode(payload, self.cls, key=self.key, spec=self.spec, encoding=encoding)
            return True
        except BusDecodeError:
            return False

    def _enc(self) -> str:
        return encoding_for(self.cls) if self.cls is not None else "application/msgpack"

    def _dump(self) -> dict[str, Any]:
        assert self.template is not None
        return self.template.model_dump(mode="python")

    def _pack(self, obj: Any) -> tuple[bytes, str]:
        return msgpack.packb(obj, use_bin_type=True), self._enc()

    def _random(self) -> tuple[bytes, str]:
        n = self.rng.choice((0, 1, 7, 64, 300, 2000))
        return self.rng.randbytes(n), self._enc()

    def _mutated(self) -> tuple[bytes, str] | None:
        assert self.template is not None
        data = bytearray(encode(self.template))
        for _ in range(self.rng.randint(1, 4)):
            data[self.rng.randrange(len(data))] = self.rng.randrange(256)
        return bytes(data), self._enc()

    def _wrong_schema(self) -> tuple[bytes, str] | None:
        other = (JointTarget(seq=1, t_ns=1, theta_ref_rad=[0.0] * self.spec.D)
                 if self.cls is not JointTarget else
                 AnomalyReport(answers_seq=1, t_ns=1, d=[0.0] * self.spec.M, flagged=[],
                               threshold=30.0))  # fmt: skip
        as_itself = self.rng.random() < 0.5
        return encode(other), encoding_for(type(other)) if as_itself else self._enc()

    def _wrong_robot(self) -> tuple[bytes, str] | None:
        obj = self._dump()
        sizes = {self.spec.M: self.other.M, self.spec.D: self.other.D}
        changed = _resize(obj, sizes)
        if "robot" in obj:
            obj["robot"], changed = "arm5", True
        return self._pack(obj) if changed else None

    def _nan_inf(self) -> tuple[bytes, str] | None:
        obj = self._dump()
        return self._pack(obj) if _poison(obj, self.rng) else None

    def _huge(self) -> tuple[bytes, str] | None:
        # a list the robot sizes (M long) made 200 000 long; else (requests, lists of other
        # lengths) 1.8 MB of random bytes
        obj = self._dump() if self.template is not None else {}
        lists = [k for k, v in obj.items() if isinstance(v, list) and len(v) == self.spec.M]
        if not lists or self.cls is None or self.key.split("/")[2] == "svc":  # a request
            return self.rng.randbytes(HUGE * 9), self._enc()
        obj[self.rng.choice(lists)] = [1.0] * HUGE
        return self._pack(obj)

    def _old_seq(self) -> tuple[bytes, str] | None:
        return encode(self.template), self._enc()  # type: ignore[arg-type]  # the template is old

    def _time_back(self) -> tuple[bytes, str] | None:
        obj = self._dump()
        obj["t_ns"] = 0
        return self._pack(obj)


def _has_time(msg: BusMessage | None) -> bool:
    return msg is not None and "t_ns" in type(msg).model_fields


def _resize(obj: dict[str, Any], sizes: dict[int, int]) -> bool:
    changed = False
    for k, v in obj.items():
        if isinstance(v, list) and len(v) in sizes and v and not isinstance(v[0], list):
            obj[k] = (v * 4)[: sizes[len(v)]]
            changed = True
    return changed


def _poison(obj: dict[str, Any], rng: random.Random) -> bool:
    spots: list[tuple[str, int | None]] = [
        (k, None) for k, v in obj.items() if isinstance(v, float)
    ]
    spots += [(k, i) for k, v in obj.items() if isinstance(v, list)
              for i, x in enumerate(v) if isinstance(x, float)]  # fmt: skip
    if not spots:
        return False
    k, i = rng.choice(spots)
    bad = rng.choice((float("nan"), float("inf"), float("-inf")))
    if i is None:
        obj[k] = bad
    else:
        obj[k][i] = bad
    return True


def send_topic(session: zenoh.Session, key: str, items: list[tuple[str, bytes, str]]) -> None:
    pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    try:
        for k, (_, payload, enc) in enumerate(items):
            pub.put(payload, encoding=zenoh.Encoding(enc))
            if k % 50 == 49:
                time.sleep(0.005)  # the services' queues are bounded: a flood only drops
    finally:
        pub.undeclare()  # type: ignore[no-untyped-call]


def send_requests(
    session: zenoh.Session, key: str, items: list[tuple[str, bytes, str]], answered: bool
) -> int:
    """Send the requests; returns the replies seen.

    ``answered`` (the router lets this identity ask): at most ``WINDOW`` requests in flight,
    the oldest's replies drained before the next is sent, so the service's bounded request
    queue never drops one unseen and every reject is counted. Otherwise the router drops every
    request: they go out in bursts of ``BURST`` that each end at a short timeout. Each get keeps
    its replies in its own channel: a get with a callback costs a thread per call
    (ZENOH_NOTES), five times the CPU on a loaded machine."""
    seen = 0
    if answered:
        pending: collections.deque[Any] = collections.deque()
        for _, payload, enc in items:
            pending.append((session.get(key, payload=payload, encoding=zenoh.Encoding(enc),
                                        timeout=ASK_TIMEOUT_S), time.monotonic()))  # fmt: skip
            if len(pending) >= WINDOW:
                replies, t0 = pending.popleft()
                seen += _drain(replies, t0, ASK_TIMEOUT_S)
        return seen + sum(_drain(replies, t0, ASK_TIMEOUT_S) for replies, t0 in pending)
    for start in range(0, len(items), BURST):
        t0 = time.monotonic()
        burst = [session.get(key, payload=payload, encoding=zenoh.Encoding(enc),
                             timeout=DENIED_TIMEOUT_S)
                 for _, payload, enc in items[start : start + BURST]]  # fmt: skip
        seen += sum(_drain(replies, t0, DENIED_TIMEOUT_S) for replies in burst)
    return seen


def _drain(replies: Any, sent_s: float, timeout_s: float) -> int:
    """The replies of one get, until it ends (its channel closes, at the latest at its timeout),
    or GRACE_S past its timeout: a get whose channel never closed once stopped the fuzz."""
    n = 0
    while True:
        try:
            item = replies.try_recv()
        except zenoh.ZError:
            return n  # ended
        if item is not None:
            n += 1
        elif time.monotonic() - sent_s > timeout_s + GRACE_S:
            log.warning("a get on the fuzz was still open %.1f s after its timeout", GRACE_S)
            return n
        else:
            time.sleep(0.001)


WINDOW = 8  # requests in flight per key: half a service's request queue (16)
BURST, DENIED_TIMEOUT_S = 2_000, 0.5  # requests the router drops: per burst, and its wait
ASK_TIMEOUT_S = 5.0  # an allowed request's wait for its reply
GRACE_S = 5.0  # how long past its timeout a get's replies are waited for


def may(identity: str, name: str) -> bool:
    """Whether the policy lets ``identity`` put (a topic) or ask (``service/op``) ``name``:
    a key nobody may use (``model_store/snapshot``) is fuzzed all the same, and the router
    must drop every payload."""
    from bus.access import POLICY

    grant = POLICY[identity]
    if "/" not in name:
        return name in grant.puts
    return name.endswith("/status") or name in grant.calls


def request_key(robot: str, name: str) -> str:
    service, op = name.split("/")
    return keys.svc(robot, service, op)
