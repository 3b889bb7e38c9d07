"""The gateway process's shell over a real loopback zenoh session (mirror backend, lock-step)."""

from __future__ import annotations

import threading
import time

import msgpack
import numpy as np
import pytest
import zenoh

from bus import build_config, request
from hw_gateway.service import GatewayService
from hw_gateway.settings import GatewaySettings
from schemas import codec, keys
from schemas.messages import (
    AuthorityRequest,
    LatchedSpec,
    LengthCommand,
    Reply,
    SensorFrame,
    SetOffsetRequest,
    SimEffectRequest,
    SimRepairRequest,
    SimRuptureRequest,
    Status,
)


def _wait(pred, timeout_s=5.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.005)
    return False


@pytest.fixture
def gateway(endpoint):
    settings = GatewaySettings(
        robot="elbow1",
        zenoh_connect=[endpoint],
        lockstep=True,
        backend={"kind": "mirror"},
        step_timeout_s=0.02,
        watchdog_timeout_s=0.1,
    )
    svc = GatewayService(settings)
    t = threading.Thread(target=svc.run, daemon=True)
    svc.stop_event.clear()
    t.start()
    assert _wait(lambda: svc.session is not None and svc.core.frames > 0)
    yield svc
    svc.stop()
    t.join(5)


@pytest.fixture
def client(endpoint):
    with zenoh.open(build_config(connect=[endpoint])) as s:
        yield s


class Answerer:
    """A stand-in controller that answers every frame with a fixed command."""

    def __init__(self, session, spec, l_ref, source="controller"):
        self.frames: list[SensorFrame] = []
        self.l_ref, self.source, self.spec = l_ref, source, spec
        self.pub = session.declare_publisher(
            keys.command("elbow1"), encoding=zenoh.Encoding(codec.encoding_for(LengthCommand))
        )
        self.on = True
        self.sub = session.declare_subscriber(keys.sensors("elbow1"), self._on)

    def _on(self, sample):
        fr = codec.decode(sample.payload.to_bytes(), SensorFrame, key="x")
        self.frames.append(fr)
        if self.on:
            cmd = LengthCommand(
                seq=fr.seq,
                answers_seq=fr.seq,
                t_ns=fr.t_ns,
                l_ref_mm=list(self.l_ref),
                source=self.source,
            )
            self.pub.put(codec.encode(cmd))


def _status(client) -> Status:
    return request(client, keys.status("elbow1", "gateway"), None, Status, timeout_s=2.0)


def test_spec_is_latched(gateway, client):
    reply = next(iter(client.get(keys.spec("elbow1"), timeout=2.0)))
    got = codec.decode(reply.ok.payload.to_bytes(), LatchedSpec, key="spec")
    assert got.spec == gateway.spec


def test_lockstep_follows_the_answers_and_refuses_foreigners(gateway, client, elbow1):
    ans = Answerer(client, elbow1, [1.0, -2.0, 3.0])
    assert _wait(lambda: len(ans.frames) > 50)
    st = _status(client)
    assert st.detail["answered_seq"] > 40
    # the mirror copies applied commands into its lengths
    assert np.allclose(ans.frames[-1].length_mm, [1.0, -2.0, 3.0], atol=1e-6)
    # a verifier command without authority is refused and counted
    foreign = LengthCommand(seq=1, answers_seq=0, t_ns=0, l_ref_mm=[9.0] * 3, source="verifier")
    client.put(
        keys.command("elbow1"),
        codec.encode(foreign),
        encoding=zenoh.Encoding(codec.encoding_for(LengthCommand)),
    )
    assert _wait(lambda: _status(client).rejects.get("command:not_authority", 0) >= 1)
    assert np.allclose(ans.frames[-1].length_mm, [1.0, -2.0, 3.0], atol=1e-6)


@pytest.mark.parametrize(
    "payload",
    [
        b"\xc1garbage",
        msgpack.packb({"seq": 1}),
        msgpack.packb(
            {"seq": 1, "answers_seq": 1, "t_ns": 0, "l_ref_mm": [1.0, 2.0], "source": "controller"}
        ),
        msgpack.packb(
            {
                "seq": 1,
                "answers_seq": 1,
                "t_ns": 0,
                "l_ref_mm": [1.0, float("nan"), 2.0],
                "source": "controller",
            }
        ),
    ],
    ids=["garbage", "missing", "shape", "nan"],
)
def test_malformed_commands_never_actuate(gateway, client, payload):
    before = _status(client)
    client.put(
        keys.command("elbow1"), payload, encoding=zenoh.Encoding(codec.encoding_for(LengthCommand))
    )
    assert _wait(lambda: sum(_status(client).rejects.values()) > sum(before.rejects.values()))
    assert gateway.core.arbiter.applied == before.detail["applied"]


def test_watchdog_holds_when_the_controller_stops(gateway, client, elbow1):
    ans = Answerer(client, elbow1, [2.0, 2.0, 2.0])
    assert _wait(lambda: len(ans.frames) > 20)
    ans.on = False
    assert _wait(lambda: _status(client).detail["watchdog_holding"])
    n = len(ans.frames)
    assert _wait(lambda: len(ans.frames) > n + 5), "lock-step goes on after its timeout"
    assert np.allclose(ans.frames[-1].length_mm, [2.0, 2.0, 2.0])
    ans.on = True
    assert _wait(lambda: not _status(client).detail["watchdog_holding"])


def test_authority_offset_and_sim_requests(gateway, client):
    k = lambda op: keys.svc("elbow1", "gateway", op)  # noqa: E731
    r = request(client, k("authority"), AuthorityRequest(source="verifier", take=True), Reply)
    assert r.ok and r.detail["holder"] == "verifier"
    r = request(client, k("authority"), AuthorityRequest(source="manual", take=True), Reply)
    assert not r.ok
    r = request(client, k("authority"), AuthorityRequest(source="verifier", take=False), Reply)
    assert r.ok and r.detail["holder"] == "controller"
    r = request(client, k("set_offset"), SetOffsetRequest(muscle=2, l_mm=33.0), Reply)
    assert r.ok and gateway.core.reading.length_mm[1] == pytest.approx(33.0)
    r = request(client, k("sim_rupture"), SimRuptureRequest(muscle=2, kind="a"), Reply)
    assert r.ok
    assert _wait(lambda: gateway.core.reading.tension_n[1] == 0.0)
    r = request(client, k("sim_rupture"), SimRuptureRequest(muscle=99, kind="a"), Reply)
    assert not r.ok, "a request for a muscle the robot lacks is answered with an error"
    assert request(client, k("sim_repair"), SimRepairRequest(muscle=2), Reply).ok
    assert _wait(lambda: gateway.core.reading.tension_n[1] > 0.0)
    r = request(client, k("sim_effect"), SimEffectRequest(name="joint_damping"), Reply)
    assert not r.ok and "unsupported" in r.error  # the mirror has no physics to change
