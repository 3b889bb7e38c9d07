"""The controller process's shell over a real loopback zenoh session."""

from __future__ import annotations

import pytest

from schemas import keys
from schemas.messages import JointTarget, LengthCommand, ModelUpdate, RuptureState, SensorFrame
from schemas.robots import load_robot
from services.controller.service import ControllerService, ControllerSettings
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
SUBSCRIBED = {
    "sensors": SensorFrame,
    "target": JointTarget,
    "model": ModelUpdate,
    "rupture": RuptureState,
}


@pytest.fixture
def controller():
    with bus() as (ep, session):
        serve_spec(session, SPEC)
        svc = ControllerService(ControllerSettings(robot="elbow1", zenoh_connect=[ep], move_s=0.0))
        with running(svc):
            yield svc, session


def test_bad_payloads_on_every_key_are_counted_and_never_actuate(controller):
    svc, session = controller
    commands = Collector(session, keys.command("elbow1"), LengthCommand)
    assert put_until(
        session, keys.model("elbow1"), model_update(SPEC, 1), lambda: svc.core.model_version == 1
    )
    assert reject_all_bad(session, SPEC, "controller", SUBSCRIBED)
    rejects = get_status(session, "elbow1", "controller").rejects
    assert {k.split(":")[0] for k in rejects} == set(SUBSCRIBED), rejects
    assert commands.got == []
    assert svc.core.model_version == 1, "a bad model never replaced the good one"
    # a good frame is answered: the silence above was the rejection, not a dead service
    put(session, keys.sensors("elbow1"), frame(SPEC, 42))
    assert wait(lambda: len(commands.got) == 1)
    assert commands.got[0].answers_seq == 42 and commands.got[0].source == "controller"


def test_model_and_rupture_versions_reach_the_status(controller):
    svc, session = controller
    assert put_until(
        session, keys.model("elbow1"), model_update(SPEC, 3), lambda: svc.core.model_version == 3
    )
    put(session, keys.rupture("elbow1"), rupture(SPEC, 2, broken=2))
    assert wait(lambda: get_status(session, "elbow1", "controller").rupture_version == 2)
    st = get_status(session, "elbow1", "controller")
    assert st.model_version == 3 and st.detail["core_rupture_version"] == 2
    assert list(svc.core.controller.r) == [1, 0, 1]
