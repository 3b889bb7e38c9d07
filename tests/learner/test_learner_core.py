"""The learner core without a bus: sampling, updates with growing versions, pause and reset."""

from __future__ import annotations

from rmae.model import RmaeModel
from schemas.messages import AnomalyReport, JointTarget
from schemas.robots import load_robot
from services.learner.core import LearnerCore
from tests.system.busutil import frame, rupture

SPEC = load_robot("elbow1")


def test_updates_pause_and_reset():
    core = LearnerCore(SPEC)
    m = RmaeModel.new(SPEC.name, SPEC.D, SPEC.M)
    m.version = 1
    core.set_model(m)
    seq, versions = 0, []
    for k in range(14):
        for _ in range(25):
            if core.on_frame(frame(SPEC, seq, theta=0.2 + 0.15 * k, f=20.0 + k)):
                versions.append(core.model.version)
            seq += 1
    assert core.detail()["n_samples"] == 14
    assert versions == list(range(2, 2 + len(versions))) and len(versions) == 14 - 10
    core.on_anomaly(
        AnomalyReport(
            answers_seq=1, t_ns=seq * 10_000_000, d=[0.0, 50.0, 0.0], flagged=[2], threshold=30.0
        )
    )
    assert core.detail()["paused"]
    assert not any(core.on_frame(frame(SPEC, seq + i, theta=2.3, f=90.0)) for i in range(30))
    assert core.on_rupture(rupture(SPEC, 1, broken=2))
    d = core.detail()
    assert not d["paused"] and d["n_samples"] == 0 and d["rupture_aware"]


def test_evaluation_targets_hold_learning_off():
    core = LearnerCore(SPEC)
    m = RmaeModel.new(SPEC.name, SPEC.D, SPEC.M)
    m.version = 1
    core.set_model(m)
    core.on_target(JointTarget(seq=1, t_ns=0, theta_ref_rad=[1.0], source="evaluation"))
    core.on_target(JointTarget(seq=2, t_ns=10_000_000_000, theta_ref_rad=[1.0]))
    for k in range(30):
        core.on_frame(frame(SPEC, k, theta=1.0, f=30.0))
    assert core.detail()["n_samples"] == 0 and core.counts["evaluation_frames"] == 30
    for k in range(1000, 1030):  # after t = 10 s the next target allows learning again
        core.on_frame(frame(SPEC, k, theta=1.0, f=30.0))
    assert core.detail()["n_samples"] == 1


def test_anchor_params_take_the_description_s_calibration_state():
    from services.learner.service import anchor_params

    theta, l_cal = SPEC.calibration_state()
    p = anchor_params(SPEC, "calibration")
    assert p == {"anchor": "calibration", "anchor_theta_rad": theta, "anchor_l_mm": l_cal}
    assert anchor_params(SPEC, "zero") == {"anchor": "zero"}
    bare = SPEC.model_copy(update={"nominal_theta_rad": None})
    assert anchor_params(bare, "calibration") == {"anchor": "none"}
