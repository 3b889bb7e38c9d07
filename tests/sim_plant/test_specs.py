"""The shipped descriptions: shapes, rupturable muscles, controllability, working ranges."""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from schemas.robot import RobotSpec
from sim_plant.model import RouteProbe
from sim_plant.statics import StaticsCommander
from tests.sim_plant.conftest import inner_targets


def test_shapes_and_rupturable(spec: RobotSpec) -> None:
    expected = {"elbow1": (1, 3, [2]), "arm5": (5, 10, [2, 8, 9])}[spec.name]
    assert (spec.D, spec.M, spec.rupturable) == expected
    assert spec.joint_names == (["elbow"] if spec.D == 1 else ["S-p", "S-r", "S-y", "E-p", "E-y"])


def test_arm5_has_one_polyarticular_muscle() -> None:
    from schemas.robots import load_robot

    spec = load_robot("arm5")
    G = RouteProbe(spec).moment_jacobian(inner_targets(spec, 50, 0))
    crosses = (np.abs(G) > 1.0).any(axis=0)  # (M, D): muscle moves with joint somewhere
    shoulder, elbow = crosses[:, :3].any(axis=1), crosses[:, 3:].any(axis=1)
    assert [m + 1 for m in np.flatnonzero(shoulder & elbow)] == [7]
    # #8 and #9 are synergists: same signs, elbow moment arms within 25 % of each other
    g8, g9 = G[:, 7, 3:], G[:, 8, 3:]
    assert np.all(np.sign(g8) == np.sign(g9))
    assert np.all(np.abs(g8[:, 0] - g9[:, 0]) < 0.25 * np.abs(g8[:, 0]))


def test_controllable_without_any_rupturable_muscle(spec: RobotSpec) -> None:
    """Every joint direction keeps a muscle pulling it, and a pure +-1 N m needs < 500 N."""
    thetas = inner_targets(spec, 40, 1)
    G = RouteProbe(spec).moment_jacobian(thetas) / 1000.0  # m/rad
    for gone in [None, *spec.rupturable]:
        keep = [i for i, m in enumerate(spec.muscles) if m.number != gone]
        for g in G[:, keep, :]:
            torque = -g.T  # (D, M'): joint torque per newton of each muscle
            for d in range(spec.D):
                for sign in (1.0, -1.0):
                    assert np.any(sign * torque[d] > 1e-3), (gone, d, sign)
                    want = np.zeros(spec.D)
                    want[d] = sign
                    f, res = nnls(torque, want)
                    assert res < 1e-6 and f.max() < 500.0, (gone, d, sign, res, f.max())


def test_lengths_and_tensions_in_network_ranges(spec: RobotSpec) -> None:
    thetas = inner_targets(spec, 60, 2)
    commander = StaticsCommander(spec)
    l_ref, f = (np.array(x) for x in zip(*(commander.command_mm(t) for t in thetas), strict=True))
    l_cur = l_ref + (f - spec.control.f_bias_n) / spec.control.k_stiff_n_per_mm  # encoder at rest
    assert np.abs(l_cur).max() < 150.0
    assert np.quantile(f, 0.95) < 200.0 and f.min() >= spec.control.f_bias_n
    nominal = commander.command_mm(np.array(spec.nominal_theta_rad))[0]
    assert np.abs(nominal).max() < 20.0  # l ~ 0 near the nominal posture


def test_calibration_state_is_what_the_twin_reads_slack_at_the_nominal_posture(
    spec: RobotSpec,
) -> None:
    from sim_plant.plant import SimPlant

    cal = spec.calibration_state()
    assert cal is not None
    theta, l_cal = cal
    origin = np.array([m.length_origin_mm for m in spec.muscles])
    route = SimPlant(spec).route_lengths_mm(np.array([theta]))[0]
    np.testing.assert_allclose(l_cal, route - origin, atol=1e-6)
    assert spec.model_copy(update={"nominal_theta_rad": None}).calibration_state() is None
