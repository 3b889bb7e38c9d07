"""The rest posture, the one posture sampler and the one sensor-frame conversion."""

from __future__ import annotations

import numpy as np
import pytest

from robot.frames import sensor_frame
from robot.postures import POSTURE_MARGIN_FRAC, posture_range, rest_posture, sample_postures
from schemas.robot import RobotSpec
from schemas.robots import load_robot


def _without_nominal(spec: RobotSpec) -> RobotSpec:
    return RobotSpec.model_validate({**spec.model_dump(), "nominal_theta_rad": None})


@pytest.mark.parametrize("robot", ["elbow1", "arm5"])
def test_rest_posture_is_the_nominal_one_else_mid_range(robot: str) -> None:
    spec = load_robot(robot)
    assert np.array_equal(rest_posture(spec), spec.nominal_theta_rad)
    bare = _without_nominal(spec)
    lo, hi = np.array(spec.joint_ranges_rad()).T
    assert np.allclose(rest_posture(bare), 0.5 * (lo + hi))
    assert np.all(rest_posture(bare) >= lo) and np.all(rest_posture(bare) <= hi)


@pytest.mark.parametrize("robot", ["elbow1", "arm5"])
def test_sampler_stays_inside_the_margin_and_is_seeded(robot: str) -> None:
    spec = load_robot(robot)
    a = sample_postures(spec, 500, np.random.default_rng(4))
    b = sample_postures(spec, 500, np.random.default_rng(4))
    lo, hi = posture_range(spec)
    assert a.shape == (500, spec.D) and np.array_equal(a, b)
    assert np.all(a >= lo) and np.all(a <= hi)
    full_lo, full_hi = np.array(spec.joint_ranges_rad()).T
    assert np.allclose(lo - full_lo, POSTURE_MARGIN_FRAC * (full_hi - full_lo))
    # the draws span the range, not a corner of it
    assert np.all(a.min(axis=0) < lo + 0.05 * (hi - lo)) and np.all(
        a.max(axis=0) > hi - 0.05 * (hi - lo)
    )


def test_sampler_draws_the_stream_the_experiments_drew_before() -> None:
    """Seeded experiments keep their targets: the same draws as rng.uniform(lo + pad, hi - pad)."""
    spec = load_robot("arm5")
    lo, hi = np.array(spec.joint_ranges_rad()).T
    pad = 0.1 * (hi - lo)
    want = np.random.default_rng(9).uniform(lo + pad, hi - pad, size=(7, spec.D))
    assert np.array_equal(sample_postures(spec, 7, np.random.default_rng(9)), want)


def test_sampler_with_accept_filters_and_says_when_it_cannot() -> None:
    spec = load_robot("elbow1")
    got = sample_postures(spec, 20, np.random.default_rng(1), accept=lambda th: th[0] > 1.2)
    assert got.shape == (20, 1) and np.all(got[:, 0] > 1.2)
    with pytest.raises(ValueError, match="found only 0 acceptable postures of 3"):
        sample_postures(spec, 3, np.random.default_rng(1), accept=lambda th: False)
    with pytest.raises(ValueError, match="margin_frac"):
        sample_postures(spec, 3, np.random.default_rng(1), margin_frac=0.5)


def test_sensor_frame_from_numpy_and_without_joint_angles() -> None:
    frame = sensor_frame(
        "elbow1", 3, np.int64(10_000_000), None, np.array([15.0, 16.0, 17.0]),
        np.array([[0.5], [1.5], [2.5]]), "hw",
    )  # fmt: skip
    assert frame.theta_rad is None and frame.seq == 3 and frame.t_ns == 10_000_000
    assert frame.tension_n == [15.0, 16.0, 17.0] and frame.length_mm == [0.5, 1.5, 2.5]
    assert all(type(x) is float for x in frame.length_mm)
    assert sensor_frame("e", 0, 0, np.array([0.2]), [1.0], [2.0], "sim").theta_rad == [0.2]
