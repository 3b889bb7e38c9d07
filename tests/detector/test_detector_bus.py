"""The detector process's shell over a real loopback zenoh session."""

from __future__ import annotations

from schemas import keys
from schemas.messages import AnomalyReport, ModelUpdate, RuptureState, SensorFrame
from schemas.robots import load_robot
from services.detector.service import DetectorService, DetectorSettings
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
    serve_spec,
    wait,
)

SPEC = load_robot("elbow1")


def test_reports_per_frame_and_rejects_bad_payloads():
    with bus() as (ep, session):
        serve_spec(session, SPEC)
        svc = DetectorService(DetectorSettings(robot="elbow1", zenoh_connect=[ep]))
        with running(svc):
            out = Collector(session, keys.anomaly("elbow1"), AnomalyReport)
            assert put_until(
                session,
                keys.model("elbow1"),
                model_update(SPEC, 1),
                lambda: svc.core.model_version == 1,
            )
            assert reject_all_bad(
                session,
                SPEC,
                "detector",
                {"sensors": SensorFrame, "model": ModelUpdate, "rupture": RuptureState},
            )
            assert out.got == []
            put(session, keys.sensors("elbow1"), frame(SPEC, 3))
            assert wait(lambda: len(out.got) == 1)
            rep = out.got[0]
            assert rep.answers_seq == 3 and rep.flagged == [] and len(rep.d) == SPEC.M
            assert get_status(session, "elbow1", "detector").detail["ready"] is False
