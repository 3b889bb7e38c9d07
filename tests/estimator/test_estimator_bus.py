"""The estimator process's shell over a real loopback zenoh session."""

from __future__ import annotations

from schemas import keys
from schemas.messages import Estimate, ModelUpdate, RuptureState, SensorFrame
from schemas.robots import load_robot
from services.estimator.service import EstimatorService, EstimatorSettings
from tests.system.busutil import (
    Collector,
    bus,
    frame,
    get_status,
    model_update,
    put,
    put_until,
    reject_all_bad,
    running,
    rupture,
    serve_spec,
    wait,
)

SPEC = load_robot("elbow1")


def test_estimates_per_frame_and_rejects_bad_payloads():
    with bus() as (ep, session):
        serve_spec(session, SPEC)
        svc = EstimatorService(EstimatorSettings(robot="elbow1", zenoh_connect=[ep], method="A"))
        with running(svc):
            out = Collector(session, keys.estimate("elbow1"), Estimate)
            assert put_until(
                session,
                keys.model("elbow1"),
                model_update(SPEC, 1),
                lambda: svc.core.model_version == 1,
            )
            assert reject_all_bad(
                session,
                SPEC,
                "estimator",
                {"sensors": SensorFrame, "model": ModelUpdate, "rupture": RuptureState},
            )
            assert out.got == []
            put(session, keys.rupture("elbow1"), rupture(SPEC, 1, broken=2))
            assert wait(lambda: svc.core.rupture_version == 1)
            put(session, keys.sensors("elbow1"), frame(SPEC, 7))
            assert wait(lambda: len(out.got) == 1)
            assert out.got[0].answers_seq == 7 and out.got[0].method == "A"
            assert get_status(session, "elbow1", "estimator").rupture_version == 1
