"""The verifier process against a mirror-backend gateway, over a real loopback zenoh session."""

from __future__ import annotations

import threading
import time

from bus import request
from hw_gateway.service import GatewayService
from hw_gateway.settings import GatewaySettings
from schemas import keys
from schemas.messages import (
    AnomalyReport,
    LengthCommand,
    MaintenanceRequest,
    ModelUpdate,
    Reply,
    RuptureState,
    SensorFrame,
    SimRuptureRequest,
    VerifyRequest,
)
from schemas.robots import load_robot
from services.verifier.service import VerifierService, VerifierSettings
from tests.system.busutil import (
    Collector,
    bus,
    get_status,
    model_update,
    put,
    put_until,
    reject_all_bad,
    running,
    serve_spec,
    wait,
)

SPEC = load_robot("elbow1")


def _gateway(ep):
    gs = GatewaySettings(
        robot="elbow1", zenoh_connect=[ep], backend={"kind": "mirror"}, watchdog_timeout_s=10.0
    )
    gw = GatewayService(gs)
    t = threading.Thread(target=gw.run, daemon=True)
    t.start()
    return gw, t


def test_manual_verify_takes_authority_classifies_and_hands_back():
    with bus() as (ep, session):
        gw, t = _gateway(ep)
        try:
            assert wait(lambda: gw.core.frames > 10, 20)
            svc = VerifierService(
                VerifierSettings(robot="elbow1", zenoh_connect=[ep], store_wait_s=0.2)
            )
            with running(svc):
                states = Collector(session, keys.rupture("elbow1"), RuptureState)
                assert put_until(
                    session,
                    keys.model("elbow1"),
                    model_update(SPEC, 1),
                    lambda: svc.core.model is not None,
                )
                assert reject_all_bad(
                    session, SPEC, "verifier", {"anomaly": AnomalyReport, "model": ModelUpdate}
                )
                # idle, it does not follow the gateway's frames (nor the commands)
                assert _msgs_in_steady(svc) and svc.status_detail()["watching"] == []
                assert all(s.version == 0 for s in states.got) and svc.core.state.version == 0
                k = lambda svc_, op: keys.svc("elbow1", svc_, op)  # noqa: E731
                assert request(
                    session,
                    k("gateway", "sim_rupture"),
                    SimRuptureRequest(muscle=2, kind="a"),
                    Reply,
                    timeout_s=10.0,
                ).ok
                assert request(
                    session,
                    k("verifier", "verify"),
                    VerifyRequest(muscles=[2]),
                    Reply,
                    timeout_s=10.0,
                ).ok
                assert wait(lambda: states.got and states.got[-1].version == 1, 20)
                assert states.got[-1].states == ["intact", "a", "intact"]
                assert wait(lambda: gw.core.arbiter.authority.holder == "controller", 5)
                assert gw.core.arbiter.applied > 0, "the pull test commanded the plant"
                st = get_status(session, "elbow1", "verifier")
                assert st.rupture_version == 1 and st.detail["verdict_a"] == 1
                steps = [e["event"] for e in st.detail["events"]]
                assert steps == ["authority_taken", "authority_released"]
                assert wait(lambda: svc.status_detail()["watching"] == [], 5)
                assert _msgs_in_steady(svc), "frames followed only while verifying"
        finally:
            gw.stop()
            t.join(10)


def _msgs_in_steady(svc, for_s: float = 0.3) -> bool:
    """Not following the gateway's ~100 frames/s: at most a stray message or two (the echo of a
    latched rupture state, a late reject) in ``for_s``, where frames would bring ~30."""
    before = svc.counters.snapshot()["msgs_in"]
    time.sleep(for_s)
    return svc.counters.snapshot()["msgs_in"] - before <= 2


def test_no_fresh_frame_abandons_the_verification_with_a_named_error():
    """No gateway: the request subscribes to frames and commands, finds none within the wait and
    is refused; bad frames and commands are counted only while it was subscribed."""
    with bus() as (ep, session):
        serve_spec(session, SPEC)
        svc = VerifierService(
            VerifierSettings(robot="elbow1", zenoh_connect=[ep], store_wait_s=0.2, fresh_wait_s=2)
        )
        with running(svc):
            # its request handlers are declared just after its status: ask until they answer
            hold_off = keys.svc("elbow1", "verifier", "maintenance")
            off = MaintenanceRequest(hold=False)
            assert wait(lambda: request(session, hold_off, off, Reply, timeout_s=0.5).ok, 20.0)
            key = keys.svc("elbow1", "verifier", "verify")
            replies: list[Reply] = []
            t = threading.Thread(
                target=lambda: replies.append(
                    request(session, key, VerifyRequest(muscles=[2]), Reply, timeout_s=10.0)
                )
            )
            t.start()
            assert wait(lambda: svc.status_detail()["watching"] == ["command", "sensors"], 5)
            assert reject_all_bad(
                session, SPEC, "verifier", {"sensors": SensorFrame, "command": LengthCommand}
            )
            t.join(10.0)
            assert replies and not replies[0].ok
            assert replies[0].error.startswith("NoFreshDataError: no sensor frame")
            detail = svc.status_detail()
            assert detail["watching"] == [] and detail["phase"] == "idle"
            assert detail["abandoned"] == 1 and "verdicts" in detail and detail["verdicts"] == {}
            events = [e["event"] for e in detail["events"]]
            assert events == ["maintenance_ended", "verification_abandoned"]
            rejected = svc.counters.rejected_total
            put(session, keys.sensors("elbow1"), b"\xc1\x00not msgpack", SensorFrame)
            time.sleep(0.2)
            assert svc.counters.rejected_total == rejected, "not subscribed any more"
