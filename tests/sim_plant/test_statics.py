"""Wrapped-route statics with stretch reach postures; straight-line commands miss them."""

from __future__ import annotations

import numpy as np

from robot.geometry import GeometricModel
from schemas.robot import RobotSpec
from schemas.robots import load_robot
from sim_plant.plant import SimPlant
from tests.sim_plant.conftest import hold, inner_targets


def _go(plant: SimPlant, l_ref: np.ndarray, seconds: float = 1.0) -> None:
    """Ramp to l_ref over half a second (as a controller would), then hold."""
    start = plant.l_ref_mm
    for w in np.linspace(0.02, 1.0, 50):
        plant.set_length_command(start + w * (l_ref - start))
        plant.advance_period()
    hold(plant, seconds)


def test_wrapped_route_statics_reach_the_posture(spec: RobotSpec) -> None:
    plant = SimPlant(spec)
    errors = []
    for theta in inner_targets(spec, 5, 11):
        _go(plant, plant.hold_command_mm(theta))
        errors.append(np.degrees(np.abs(plant.true_joint_angles() - theta)).max())
    assert max(errors) < 3.0, errors


def test_straight_line_commands_miss_where_routes_wrap() -> None:
    spec = load_robot("elbow1")
    plant, geo = SimPlant(spec), GeometricModel(spec)
    misses = []
    for theta in np.radians([[40.0], [70.0], [100.0], [125.0]]):
        f = plant._statics.tensions_n(theta)  # the true tensions: only the route model differs
        l_geo = geo.lengths_mm(theta[None], f[None])[0]
        l_ref = l_geo - (f - spec.control.f_bias_n) / spec.control.k_stiff_n_per_mm
        _go(plant, l_ref)
        misses.append(np.degrees(abs(plant.true_joint_angles()[0] - theta[0])))
    assert max(misses) > 5.0, misses  # measurably wrong ...
    assert np.argmax(misses) >= 2  # ... most where the extensor wraps most (flexed)
