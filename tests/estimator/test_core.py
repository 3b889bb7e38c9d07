"""The estimator core without a bus."""

from __future__ import annotations

import numpy as np
import pytest

from rmae.model import RmaeModel
from schemas import load_robot
from schemas.messages import RuptureState, SensorFrame
from services.estimator.core import EstimatorCore


@pytest.fixture(scope="module")
def spec():
    return load_robot("elbow1")


def _frame(spec, seq):
    return SensorFrame(
        robot=spec.name,
        seq=seq,
        t_ns=seq * 10_000_000,
        theta_rad=[0.5],
        tension_n=[20.0] * spec.M,
        length_mm=[1.0] * spec.M,
        source="sim",
    )


@pytest.mark.parametrize("method", ["plain", "A", "A_prime"])
def test_estimate_per_frame(spec, method):
    core = EstimatorCore(spec, method=method)
    assert core.on_frame(_frame(spec, 0)) is None
    m = RmaeModel.new(spec.name, spec.D, spec.M)
    m.version = 1
    core.on_model(m)
    core.on_rupture(
        RuptureState(
            version=1, t_ns=0, r=[1, 0, 1], states=["intact", "a", "intact"], offsets_mm=[0.0] * 3
        )
    )
    est = core.on_frame(_frame(spec, 4))
    assert est is not None and est.answers_seq == 4 and est.method == method
    assert len(est.theta_est_rad) == spec.D and np.all(np.isfinite(est.theta_est_rad))
