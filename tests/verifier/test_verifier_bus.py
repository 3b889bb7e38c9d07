"""The verifier process against a mirror-backend gateway, over a real loopback zenoh session."""

from __future__ import annotations

import threading

from hw_gateway.service import GatewayService
from hw_gateway.settings import GatewaySettings
from schemas import keys
from schemas.messages import (
    AnomalyReport,
    LengthCommand,
    ModelUpdate,
    Reply,
    RuptureState,
    SensorFrame,
    SimRuptureRequest,
    VerifyRequest,
)
from schemas.robots import load_robot
from services.runtime import request
from services.verifier.service import VerifierService, VerifierSettings
from tests.system.busutil import (
    Collector,
    bus,
    get_status,
    model_update,
    put_until,
    reject_all_bad,
    running,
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
                    session,
                    SPEC,
                    "verifier",
                    {
                        "sensors": SensorFrame,
                        "anomaly": AnomalyReport,
                        "command": LengthCommand,
                        "model": ModelUpdate,
                    },
                )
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
        finally:
            gw.stop()
            t.join(10)
