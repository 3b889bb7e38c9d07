"""The service skeleton over real loopback zenoh sessions (Python router, multicast off)."""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zenoh

from bus import (
    CoreService,
    RequestError,
    ServiceBase,
    ServiceCore,
    ServiceSettings,
    build_config,
    request,
)
from schemas import codec, keys
from schemas import messages as m
from schemas.robot import RobotSpec


class Probe(ServiceBase):
    name = "probe"
    spec_from_bus = False

    def setup(self) -> None:
        self.got: list[m.SensorFrame] = []
        self.inbox = self.subscribe(keys.sensors(self.robot), m.SensorFrame, self.got.append)
        self.serve("verify", m.VerifyRequest, self.on_verify)

    def on_verify(self, req: m.VerifyRequest) -> m.Reply:
        if req.muscles == [3]:
            raise RuntimeError("pull test failed")
        return m.Reply(ok=True, detail={"muscles": req.muscles})

    def status_detail(self) -> dict:
        return {"phase": "probing", "gain": np.float32(0.5), "d": np.arange(3), "where": Path("/x")}


def _client(endpoint: str) -> zenoh.Session:
    return zenoh.open(build_config(connect=[endpoint]))


def _frame(seq: int, **change: object) -> dict:
    base = m.SensorFrame(
        robot="toy",
        seq=seq,
        t_ns=seq,
        theta_rad=[0.1],
        tension_n=[1.0] * 3,
        length_mm=[5.0] * 3,
        source="sim",
    ).model_dump()
    return {**base, **change}


def _wait(pred, timeout_s: float = 3.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return False


def _rupture(version: int) -> m.RuptureState:
    return m.RuptureState(
        version=version,
        t_ns=version,
        r=[1, 0, 1],
        states=["intact", "a", "intact"],
        offsets_mm=[0.0] * 3,
    )


@pytest.mark.parametrize("rx", ["ring", "callback"])
def test_malformed_payloads_are_counted_and_never_delivered(
    make_settings, endpoint, spec, rx
) -> None:
    probe = Probe(make_settings(bus_rx=rx))
    with probe, _client(endpoint) as pub_session:
        probe.set_spec(spec)
        key = keys.sensors("toy")
        enc = zenoh.Encoding(codec.encoding_for(m.SensorFrame))
        pub = pub_session.declare_publisher(key, encoding=enc)
        assert _wait(lambda: pub.matching_status.matching)
        bad = [
            b"\xc1garbage",
            msgpack.packb(_frame(1, tension_n=[1.0, math.nan, 1.0])),
            msgpack.packb(_frame(2, theta_rad=[0.1, 0.2])),  # D is 1
            msgpack.packb({**_frame(3), "seq": "x"}),
            msgpack.packb(_frame(4, tension_n=[1e9, 0.0, 0.0])),
        ]
        for payload in bad:
            pub.put(payload)
        pub_session.put(
            key,
            msgpack.packb(_frame(5)),
            encoding=zenoh.Encoding(codec.encoding_for(m.LengthCommand)),
        )
        pub.put(msgpack.packb(_frame(6)))
        assert _wait(lambda: len(probe.got) == 1 and probe.counters.rejected_total == 6)
        assert [f.seq for f in probe.got] == [6]
        status = request(pub_session, keys.status("toy", "probe"), None, m.Status)
        assert status.rejects == {
            "sensors:msgpack": 1,
            "sensors:finite_number": 1,
            "sensors:shape": 2,
            "sensors:int_type": 1,
            "sensors:encoding": 1,
        }
        assert status.msgs_in == 7 and status.last_seq == 6


def test_frames_before_the_spec_is_known_are_refused(make_settings, endpoint, spec) -> None:
    with Probe(make_settings()) as probe, _client(endpoint) as s:
        enc = zenoh.Encoding(codec.encoding_for(m.SensorFrame))
        pub = s.declare_publisher(keys.sensors("toy"), encoding=enc)
        assert _wait(lambda: pub.matching_status.matching)
        pub.put(msgpack.packb(_frame(1)))
        assert _wait(lambda: probe.counters.rejects.get("sensors:no_spec") == 1)
        probe.set_spec(spec)
        pub.put(msgpack.packb(_frame(2)))
        assert _wait(lambda: [f.seq for f in probe.got] == [2])


def test_status_queryable_answers(make_settings, endpoint) -> None:
    with Probe(make_settings()), _client(endpoint) as s:
        status = request(s, keys.status("toy", "probe"), None, m.Status, timeout_s=2.0)
        assert status.service == "probe" and status.detail["phase"] == "probing"
        assert status.detail["gain"] == 0.5 and status.detail["d"] == [0, 1, 2]
        assert status.detail["where"] == "/x"
        assert status.rupture_version is None and status.msgs_in == 0


def test_requests_are_served_and_bad_ones_answered(make_settings, endpoint, spec) -> None:
    with Probe(make_settings()) as probe, _client(endpoint) as s:
        probe.set_spec(spec)
        key = keys.svc("toy", "probe", "verify")
        ok = request(s, key, m.VerifyRequest(muscles=[1, 2]), m.Reply)
        assert ok.ok and ok.detail == {"muscles": [1, 2]}
        failed = request(s, key, m.VerifyRequest(muscles=[3]), m.Reply)
        assert not failed.ok and "pull test failed" in (failed.error or "")
        unknown_muscle = request(s, key, m.VerifyRequest(muscles=[7]), m.Reply)
        assert not unknown_muscle.ok and "malformed" in (unknown_muscle.error or "")
        assert probe.counters.rejects == {"verify:shape": 1}
        served = probe.counters.msgs_in
        wild = [r for r in s.get("rmae/toy/**", timeout=1.0) if r.ok is not None]
        assert {str(r.ok.key_expr) for r in wild} == {"rmae/toy/svc/probe/status"}
        assert probe.counters.msgs_in == served  # the wildcard get never reached verify
        try:
            request(s, key, m.VerifyRequest(muscles=[7]), m.Status)
        except RequestError as exc:
            assert "malformed" in str(exc)
        else:
            raise AssertionError("a Reply(ok=False) must raise for a typed request")
        try:
            request(s, keys.svc("toy", "nobody", "x"), None, m.Reply, timeout_s=0.3)
        except RequestError as exc:
            assert "no reply" in str(exc)
        else:
            raise AssertionError("a request nobody serves must raise")


class Holder(ServiceBase):
    name = "holder"
    spec_from_bus = False

    def setup(self) -> None:
        self.rupture = self.latched(keys.rupture(self.robot), m.RuptureState)


@dataclass
class FollowerCore(ServiceCore):
    seen: list[int] = field(default_factory=list)
    arrived: threading.Event = field(default_factory=threading.Event)

    def apply_rupture(self, old: m.RuptureState | None, new: m.RuptureState) -> None:
        self.seen.append(new.version)
        self.arrived.set()


class Follower(CoreService[ServiceSettings, FollowerCore]):
    """A service on the core/shell contract that follows the latched rupture state."""

    name = "follower"
    follows = ("rupture",)

    def build_core(self, spec: RobotSpec) -> FollowerCore:
        return FollowerCore()

    @property
    def seen(self) -> list[int]:
        assert self.core is not None
        return self.core.seen

    @property
    def arrived(self) -> threading.Event:
        assert self.core is not None
        return self.core.arrived

    @property
    def rupture_version(self) -> int | None:
        return self.versions()[1]


def test_latched_value_reaches_a_late_joiner_within_1s(make_settings, spec) -> None:
    with Holder(make_settings()) as holder:
        holder.set_spec(spec)
        spec_pub = holder.latched(keys.spec("toy"), m.LatchedSpec)
        spec_pub.put(m.LatchedSpec(spec=spec))
        holder.rupture.put(_rupture(3))
        t0 = time.monotonic()
        with Follower(make_settings()) as late:
            assert late.arrived.wait(1.0), "late joiner did not get the latched value in 1 s"
            elapsed = time.monotonic() - t0
            assert late.spec == spec  # the robot spec came latched too
            holder.rupture.put(_rupture(4))
            assert _wait(lambda: late.seen == [3, 4])
            assert late.rupture_version == 4
            assert late.status().rupture_version == 4
        assert elapsed < 1.0


def test_latched_subscriber_started_before_the_publisher(make_settings, spec) -> None:
    early = Follower(make_settings())
    early.set_spec(spec)  # known locally: its core is built before any publisher exists
    with early:
        time.sleep(0.2)
        with Holder(make_settings()) as holder:
            holder.rupture.put(_rupture(1))
            assert early.arrived.wait(2.0)
            assert early.seen == [1]


def test_liveliness_token_appears_and_disappears(make_settings, endpoint) -> None:
    events: list[tuple[str, str]] = []
    with _client(endpoint) as s:
        s.liveliness().declare_subscriber(
            keys.alive_all("toy"), lambda smp: events.append((str(smp.key_expr), _kind(smp)))
        )
        time.sleep(0.1)
        with Probe(make_settings()):
            assert _wait(lambda: ("rmae/toy/alive/probe", "PUT") in events)
            # a get right after the token's PUT event can still come back empty: retry briefly
            assert _wait(lambda: _alive(s) == ["rmae/toy/alive/probe"])
        assert _wait(lambda: ("rmae/toy/alive/probe", "DELETE") in events)


def test_zenoh_config_defaults() -> None:
    conf = build_config(connect=["tcp/127.0.0.1:1"])
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("connect/timeout_ms")) == -1
    assert json.loads(conf.get_json("transport/shared_memory/enabled")) is False


def _kind(sample: zenoh.Sample) -> str:
    return "PUT" if sample.kind == zenoh.SampleKind.PUT else "DELETE"


def _alive(session: zenoh.Session) -> list[str]:
    replies = session.liveliness().get(keys.alive_all("toy"), timeout=1.0)
    return [str(r.ok.key_expr) for r in replies if r.ok is not None]


class Broken(ServiceBase):
    name = "broken"
    spec_from_bus = False

    def status_detail(self) -> dict:
        raise RuntimeError("detail failed")


def test_a_failing_status_detail_still_answers(make_settings, endpoint) -> None:
    with Broken(make_settings()), _client(endpoint) as s:
        status = request(s, keys.status("toy", "broken"), None, m.Status)
        assert status.detail["status_error"] == "RuntimeError: detail failed"


@pytest.mark.parametrize("rx", ["ring", "callback"])
def test_unsubscribe_at_run_time_stops_delivery_and_counting(
    make_settings, endpoint, spec, rx
) -> None:
    """A subscription made and undeclared while the service runs, the last one from inside its
    own handler: nothing more is delivered, decoded or counted for its key."""
    with Probe(make_settings(bus_rx=rx)) as probe, _client(endpoint) as s:
        probe.set_spec(spec)
        probe.unsubscribe(probe.inbox)
        probe.unsubscribe(probe.inbox)  # twice: a no-op
        key = keys.command("toy")
        got: list[m.LengthCommand] = []

        def on_command(cmd: m.LengthCommand) -> None:
            got.append(cmd)
            if cmd.seq == 3:
                probe.unsubscribe(inbox)  # from its own worker thread

        inbox = probe.subscribe(key, m.LengthCommand, on_command, capacity=8)
        enc = zenoh.Encoding(codec.encoding_for(m.LengthCommand))
        pub = s.declare_publisher(key, encoding=enc)
        assert _wait(lambda: pub.matching_status.matching)

        def cmd(seq: int) -> bytes:
            c = m.LengthCommand(
                seq=seq, answers_seq=seq, t_ns=seq, l_ref_mm=[5.0] * 3, source="controller"
            )
            return codec.encode(c)

        for seq in (1, 2, 3):
            pub.put(cmd(seq))
        assert _wait(lambda: [c.seq for c in got] == [1, 2, 3])
        assert _wait(lambda: not pub.matching_status.matching)
        n_in = probe.counters.snapshot()["msgs_in"]
        for seq in (4, 5):
            pub.put(cmd(seq))
        pub.put(b"\xc1garbage")
        frame_enc = zenoh.Encoding(codec.encoding_for(m.SensorFrame))
        s.put(keys.sensors("toy"), msgpack.packb(_frame(1)), encoding=frame_enc)
        time.sleep(0.2)
        assert [c.seq for c in got] == [1, 2, 3] and probe.got == []
        assert probe.counters.snapshot()["msgs_in"] == n_in and probe.counters.rejected_total == 0
        again = probe.subscribe(key, m.LengthCommand, got.append)  # and declared anew
        assert _wait(lambda: pub.matching_status.matching)
        pub.put(cmd(6))
        assert _wait(lambda: [c.seq for c in got] == [1, 2, 3, 6])
        probe.unsubscribe(again)


def test_a_ring_inbox_keeps_the_newest_frames_and_counts_the_dropped(
    make_settings, endpoint, spec
) -> None:
    """rx=ring: a handler slower than the frames sees the newest ones in order, on the inbox's
    own reader thread, and the frames the ring dropped are counted from the seq gaps."""
    release = threading.Event()
    seen: list[tuple[int, str]] = []

    class Slow(ServiceBase):
        name = "slow"
        spec_from_bus = False

        def setup(self) -> None:
            self.subscribe(keys.sensors(self.robot), m.SensorFrame, self.on_frame, capacity=4)

        def on_frame(self, frame: m.SensorFrame) -> None:
            seen.append((frame.seq, threading.current_thread().name))
            release.wait(5.0)

    with Slow(make_settings(bus_rx="ring")) as slow, _client(endpoint) as s:
        slow.set_spec(spec)
        enc = zenoh.Encoding(codec.encoding_for(m.SensorFrame))
        pub = s.declare_publisher(keys.sensors("toy"), encoding=enc)
        assert _wait(lambda: pub.matching_status.matching)
        pub.put(msgpack.packb(_frame(1)))
        assert _wait(lambda: len(seen) == 1)  # its handler now holds the reader
        for seq in range(2, 21):
            pub.put(msgpack.packb(_frame(seq)))
        time.sleep(0.3)
        release.set()
        assert _wait(lambda: seen and seen[-1][0] == 20)
        seqs = [q for q, _ in seen]
        assert seqs == sorted(seqs) and len(seqs) <= 1 + 4, seqs  # the ring holds 4
        assert all(name.startswith("rmae-rx-") for _, name in seen)
        snap = slow.counters.snapshot()
        assert snap["dropped"] == 20 - len(seqs) and snap["last_seq"] == 20


@pytest.mark.parametrize("rx", ["ring", "callback"])
def test_a_stale_or_replayed_sensor_frame_is_refused_and_a_restarted_gateway_is_taken(
    make_settings, endpoint, spec, rx
) -> None:
    now = time.time_ns()
    with Probe(make_settings(bus_rx=rx)) as probe, _client(endpoint) as s:
        probe.set_spec(spec)
        enc = zenoh.Encoding(codec.encoding_for(m.SensorFrame))
        pub = s.declare_publisher(keys.sensors("toy"), encoding=enc)
        assert _wait(lambda: pub.matching_status.matching)
        sent = [
            (now, 1), (now, 2), (now, 2), (now, 1), (now, 3),  # a copy, a replay
            (now - 10**9, 50),  # a frame of an earlier gateway run
            (now + 10**9, 0),  # the gateway restarted: its count starts anew
            (now + 10**9, 1),
            (now, 4),  # the run before the restart
            (now + 10**9, 2),
        ]  # fmt: skip
        for epoch, seq in sent:
            pub.put(msgpack.packb({**_frame(seq), "epoch_ns": epoch}))
        assert _wait(lambda: len(probe.got) == 6 and probe.counters.rejected_total == 4)
        assert [(f.epoch_ns, f.seq) for f in probe.got] == [
            (now, 1), (now, 2), (now, 3), (now + 10**9, 0), (now + 10**9, 1), (now + 10**9, 2)
        ]  # fmt: skip
        assert probe.counters.rejects == {"sensors:stale": 4}


def test_frame_order_follows_one_run_until_it_falls_silent() -> None:
    from bus.endpoints import SILENT_RUN_S, FrameOrder

    t = [0.0]
    order = FrameOrder(clock=lambda: t[0])

    def admit(epoch: int, seq: int) -> str | None:
        return order.admit(m.SensorFrame.model_validate({**_frame(seq), "epoch_ns": epoch}))

    assert [admit(100, q) for q in (1, 2, 2, 1)] == [None, None, "stale", "stale"]
    assert admit(10**18, 0) is None  # one frame of a run far ahead (forged, or a clock ahead)
    t[0] += 0.5
    assert admit(100, 3) == "stale"  # the run followed is the newer one while it is live
    t[0] += SILENT_RUN_S
    assert admit(100, 4) is None  # it fell silent: the real gateway is followed again
    assert admit(100, 4) == "stale"
    t[0] += SILENT_RUN_S + 0.1
    assert admit(50, 0) is None  # restarted after its clock was set back: taken once silent
    assert [admit(50, 1), admit(50, 1)] == [None, "stale"]
