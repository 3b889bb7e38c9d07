"""Conformance of every twin: readings, bounds, commands, determinism, lifecycle errors."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.robot import RobotSpec
from sim_plant.plant import NoiseSpec, PlantError, SimPlant
from tests.sim_plant.conftest import hold, inner_targets


def test_reading_shapes_units_and_bounds(plant: SimPlant, spec: RobotSpec) -> None:
    r = plant.read()
    assert r.t_ns == 0 and plant.time_s == 0.0
    assert r.theta_rad.shape == (spec.D,) and r.tension_n.shape == (spec.M,)
    assert r.length_mm.shape == (spec.M,)
    np.testing.assert_allclose(r.theta_rad, spec.nominal_theta_rad, atol=0.01)
    assert np.all(r.tension_n >= spec.control.f_bias_n - 1.0)
    assert np.all(r.tension_n <= spec.control.tension_max_n)
    assert np.abs(r.length_mm).max() < 20.0  # l ~ 0 at the nominal posture
    np.testing.assert_array_equal(plant.joint_angles(), r.theta_rad)
    np.testing.assert_array_equal(plant.muscle_tensions(), r.tension_n)
    np.testing.assert_array_equal(plant.muscle_lengths(), r.length_mm)


def test_time_advances_by_periods(plant: SimPlant, spec: RobotSpec) -> None:
    r = plant.advance_period()
    assert r.t_ns == round(spec.control.period_s * 1e9)
    plant.step(3)
    assert plant.t_ns == r.t_ns + 3 * round(spec.control.timestep_s * 1e9)


def test_moving_keeps_readings_in_bounds(plant: SimPlant, spec: RobotSpec) -> None:
    lo, hi = np.array(spec.joint_ranges_rad()).T
    for theta in inner_targets(spec, 3, 5):
        plant.set_length_command(plant.hold_command_mm(theta))
        hold(plant, 0.6)
        r = plant.read()
        assert np.all(np.isfinite(r.theta_rad)) and np.all(np.isfinite(r.tension_n))
        assert np.all(r.theta_rad > lo - 0.05) and np.all(r.theta_rad < hi + 0.05)
        assert np.all(r.tension_n > -1.0) and np.all(r.tension_n < spec.control.tension_max_n + 50)
        assert np.abs(r.length_mm).max() < 200.0


def test_stiffness_loop_at_rest(plant: SimPlant, spec: RobotSpec) -> None:
    """At rest each wire carries f_send = f_bias + max(0, K (l - l_ref)), within friction."""
    hold(plant, 0.5)
    r, c = plant.read(), spec.control
    f_send = c.f_bias_n + np.maximum(0.0, c.k_stiff_n_per_mm * (r.length_mm - plant.l_ref_mm))
    np.testing.assert_allclose(r.tension_n, f_send, atol=1.5)


def test_bad_commands_are_refused_and_not_acted_on(plant: SimPlant, spec: RobotSpec) -> None:
    before = plant.l_ref_mm
    for bad in [np.zeros(spec.M + 1), np.full(spec.M, np.nan), np.full(spec.M, np.inf)]:
        with pytest.raises(PlantError, match="l_ref_mm"):
            plant.set_length_command(bad)
    np.testing.assert_array_equal(plant.l_ref_mm, before)
    with pytest.raises(PlantError, match="theta_rad"):
        plant.reset(np.full(spec.D, 10.0))
    with pytest.raises(PlantError, match="no muscle"):
        plant.rupture(spec.M + 1, "a")
    with pytest.raises(PlantError, match="kind"):
        plant.rupture(1, "c")  # type: ignore[arg-type]
    with pytest.raises(PlantError, match="offset"):
        plant.rupture(1, "b", offset_mm=0.0)
    with pytest.raises(PlantError, match="not ruptured"):
        plant.repair(1)


def test_commands_clip_to_the_commandable_range(plant: SimPlant, spec: RobotSpec) -> None:
    plant.set_length_command(np.full(spec.M, 1e4))
    assert np.all(plant.l_ref_mm == spec.control.length_range_mm[1])


def _run(spec: RobotSpec, seed: int) -> np.ndarray:
    plant = SimPlant(spec, noise=NoiseSpec(theta_rad=1e-3, tension_n=0.5, length_mm=0.1), seed=seed)
    theta = inner_targets(spec, 1, 9)[0]
    plant.set_length_command(plant.hold_command_mm(theta))
    rows = []
    for _ in range(30):
        r = plant.advance_period()
        rows.append(np.concatenate([r.theta_rad, r.tension_n, r.length_mm]))
    return np.array(rows)


def test_same_seed_is_bit_identical_and_noise_is_seeded(spec: RobotSpec) -> None:
    a, b, c = _run(spec, 4), _run(spec, 4), _run(spec, 5)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.abs(a - c).max() < 5.0  # only the noise differs


def test_noise_has_the_requested_spread(spec: RobotSpec) -> None:
    plant = SimPlant(spec, noise=NoiseSpec(tension_n=2.0), seed=1)
    x = []
    for _ in range(200):
        plant.step(1)
        x.append(plant.muscle_tensions() - plant.true_tensions_n())
    assert 1.6 < np.std(x) < 2.4


def test_reset_restores_intact_robot(plant: SimPlant, spec: RobotSpec) -> None:
    number = spec.rupturable[0]
    plant.rupture(number, "a")
    plant.reinit_length_origin(1, 33.0)
    hold(plant, 0.2)
    plant.reset()
    assert plant.ruptures() == {} and plant.t_ns == 0
    assert plant.muscle_tensions()[spec.muscle_index(number)] > spec.control.f_bias_n - 1.0
    assert abs(plant.muscle_lengths()[0]) < 20.0
