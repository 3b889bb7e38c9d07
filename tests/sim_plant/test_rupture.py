"""Rupture injection on every twin: (a) no force, over-wind stop; (b) origin offset; repair."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.robot import RobotSpec
from sim_plant.plant import SimPlant
from tests.sim_plant.conftest import hold


def test_rupture_a_drops_tension_at_once_and_winds_to_the_limit(
    plant: SimPlant, spec: RobotSpec
) -> None:
    c = spec.control
    for number in spec.rupturable:
        plant.reset()
        i = spec.muscle_index(number)
        assert plant.muscle_tensions()[i] > c.f_bias_n - 1.0
        plant.rupture(number, "a")
        assert abs(plant.muscle_tensions()[i]) < 1e-6  # at once, same instant
        f, l = [], []
        for _ in range(250):
            r = plant.advance_period()
            f.append(r.tension_n[i])
            l.append(r.length_mm[i])
        assert np.abs(f).max() < 1e-6  # and stays there
        limit = plant.l_ref_mm[i] - c.dl_verify_max_mm
        assert l[-1] < l[0] - 0.9 * c.dl_verify_max_mm  # the motor wound under f_bias ...
        assert abs(l[-1] - limit) < 3.0 and min(l) > limit - 3.0  # ... and stopped at the limit
        assert np.abs(np.diff(l[-20:])).max() < 0.05
        others = [k for k in range(spec.M) if k != i]
        assert np.all(np.asarray(plant.muscle_tensions())[others] > c.f_bias_n - 1.0)


def test_rupture_a_with_held_length(plant: SimPlant, spec: RobotSpec) -> None:
    number = spec.rupturable[0]
    i = spec.muscle_index(number)
    plant.rupture(number, "a", hold_length_mm=100.0)
    hold(plant, 1.0)
    assert plant.muscle_lengths()[i] == 100.0 and abs(plant.muscle_tensions()[i]) < 1e-6


def test_rupture_b_pulls_again_with_shifted_origin(plant: SimPlant, spec: RobotSpec) -> None:
    c = spec.control
    number = spec.rupturable[-1]
    i = spec.muscle_index(number)
    hold(plant, 0.3)
    plant.rupture(number, "b", offset_mm=40.0)
    hold(plant, 1.5)
    # the encoder origin moved by exactly the offset: same physical wire, reading 40 mm shorter
    np.testing.assert_allclose(plant.true_muscle_lengths()[i] - plant.muscle_lengths()[i], 40.0)
    # the muscle works: the verifier's pull test raises its tension
    f0 = plant.muscle_tensions()[i]
    l_ref = plant.l_ref_mm
    l_ref[i] = plant.muscle_lengths()[i] - c.dl_verify_pull_mm
    plant.set_length_command(l_ref)
    hold(plant, 0.5)
    assert plant.muscle_tensions()[i] > f0 + c.df_verify_thre_n


def test_repair_returns_to_intact(plant: SimPlant, spec: RobotSpec) -> None:
    number = spec.rupturable[0]
    i = spec.muscle_index(number)
    theta0 = plant.true_joint_angles()
    plant.rupture(number, "a")
    hold(plant, 1.0)
    plant.repair(number)
    assert plant.ruptures() == {}
    hold(plant, 1.5)
    f_send = spec.control.f_bias_n + spec.control.k_stiff_n_per_mm * max(
        0.0, plant.muscle_lengths()[i] - plant.l_ref_mm[i]
    )
    assert abs(plant.muscle_tensions()[i] - f_send) < 2.0
    assert np.degrees(np.abs(plant.true_joint_angles() - theta0)).max() < 3.0


def test_reinit_length_origin(plant: SimPlant, spec: RobotSpec) -> None:
    before = plant.muscle_lengths()
    plant.reinit_length_origin(1, 12.5)
    after = plant.muscle_lengths()
    assert after[0] == pytest.approx(12.5, abs=1e-9)
    np.testing.assert_array_equal(after[1:], before[1:])
    hold(plant, 0.2)
    assert (
        abs(plant.muscle_lengths()[0] - (plant.true_muscle_lengths()[0] + 12.5 - before[0])) < 1e-6
    )


@pytest.mark.parametrize(("robot", "number"), [("elbow1", 2), ("arm5", 9)])
def test_motor_off_keeps_the_wire_and_loses_the_pull(robot: str, number: int) -> None:
    """motor_off: the tension collapses to the motor's friction and damping while the joint
    drives the wire (the length reading moves with the route); the others keep working."""
    from schemas.robots import load_robot

    spec = load_robot(robot)
    plant = SimPlant(spec, seed=0)
    i = spec.muscle_index(number)
    hold = plant.l_ref_mm.copy()
    for _ in range(30):
        plant.set_length_command(hold)
        plant.advance_period()
    assert plant.read().tension_n[i] > 0.5 * spec.control.f_bias_n
    plant.rupture(number, "motor_off")
    assert plant.ruptures()[number].kind == "motor_off"
    f = []
    for _ in range(100):
        plant.set_length_command(hold)
        plant.advance_period()
        f.append(plant.read().tension_n[i])
    assert np.median(f[20:]) < 0.2 * spec.control.f_bias_n
    others = np.delete(plant.read().tension_n, i)
    assert np.all(others > 0.5 * spec.control.f_bias_n), "the other muscles still pull"
    plant.repair(number)
    for _ in range(50):
        plant.set_length_command(hold)
        plant.advance_period()
    assert plant.read().tension_n[i] > 0.5 * spec.control.f_bias_n
