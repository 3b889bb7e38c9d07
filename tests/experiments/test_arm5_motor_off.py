"""The motor-off rupture's verdict on arm5: #9's motor switched off half way through a motion
with the elbow bent is raised by the guard from the first frames (the learned detector has no
model yet) and its pull test finds no tension rise: verdict (a); #9's wire cut reads (a) too."""

from __future__ import annotations

import pytest

from experiments.arm5.seed import Arm5, Config
from rmae import AnomalyDetector, DetectParams, InitParams, blas_threads


@pytest.fixture(scope="module")
def arm() -> Arm5:
    blas_threads(1)
    cfg = Config(init=InitParams(n_samples=4000, epochs=8), n_targets=2)
    return Arm5(0, cfg)


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "number"), [("motor_off", 9), ("a", 9)])
def test_a_dead_motor_or_a_cut_wire_reads_a(arm: Arm5, kind: str, number: int) -> None:
    model = arm.initial_model()
    det = AnomalyDetector(model, DetectParams(min_samples=10))  # no samples: no learned model
    res = arm.detection(model, det, cases=((kind, number, kind),))[kind]
    assert res["detected"] and res["raised_by"] == "guard"
    assert 0.0 < res["time_to_detect_s"] < 0.5
    assert res["flagged_muscles"] == [number]
    assert res["verdicts"] == {str(number): "a"}
    assert res["peak_tension_n"] < 10.0  # the pull finds nothing to pull against
