"""The straight-line geometric model: right where routes are straight, wrong where they wrap."""

from __future__ import annotations

import numpy as np

from robot.geometry import GeometricModel
from schemas.robot import RobotSpec
from schemas.robots import load_robot
from sim_plant.model import RouteProbe
from tests.sim_plant.conftest import inner_targets


def _sweep(spec: RobotSpec, n: int = 80) -> np.ndarray:
    lo, hi = np.array(spec.joint_ranges_rad()).T
    return np.random.default_rng(0).uniform(lo, hi, size=(n, spec.D))


def test_elbow1_geometric_model_is_wrong_by_30mm_where_routes_wrap() -> None:
    spec = load_robot("elbow1")
    theta = np.linspace(*spec.joints[0].range_rad, 49)[:, None]
    err = RouteProbe(spec).route_lengths_mm(theta) - GeometricModel(spec).route_lengths_mm(theta)
    assert np.abs(err[:, 2]).max() >= 30.0  # the extensor wraps the joint cylinder
    assert np.abs(err[:, :2]).max() < 1.0  # the flexors hardly do: the model is right there


def test_arm5_geometric_model_misses_on_wrapping_muscles() -> None:
    spec = load_robot("arm5")
    theta = _sweep(spec)
    err = np.abs(
        RouteProbe(spec).route_lengths_mm(theta) - GeometricModel(spec).route_lengths_mm(theta)
    )
    assert err[:, 9].max() > 30.0  # triceps over the elbow
    straight = [i for i, m in enumerate(spec.muscles) if not m.wraps]
    assert err[:, straight].max() < 1e-6


def test_lengths_use_the_twins_origin_and_elastic_law(spec: RobotSpec) -> None:
    geo = GeometricModel(spec)
    theta = np.array([spec.nominal_theta_rad])
    f = np.full((1, spec.M), spec.control.f_bias_n)
    straight = [i for i, m in enumerate(spec.muscles) if not m.wraps]
    if straight:  # at the nominal posture l = 0 under f_bias (where the model is right)
        np.testing.assert_allclose(geo.lengths_mm(theta, f)[0, straight], 0.0, atol=1e-6)
    x = geo.stretch_mm(np.array([[100.0] * spec.M]))[0]
    e = spec.muscles[0].elastic
    assert abs(e.k1_n_per_m * x[0] / 1000 + e.k2_n_per_m2 * (x[0] / 1000) ** 2 - 100.0) < 1e-6
    assert np.all(geo.stretch_mm(np.zeros((1, spec.M))) == 0.0)


def test_jacobian_matches_finite_differences_and_batches(spec: RobotSpec) -> None:
    geo = GeometricModel(spec)
    theta = _sweep(spec, 7)
    G = geo.jacobian(theta)
    assert G.shape == (7, spec.M, spec.D)
    h = 1e-4
    for d in range(spec.D):
        step = np.zeros(spec.D)
        step[d] = h
        fd = (geo.lengths_mm(theta + step) - geo.lengths_mm(theta - step)) / (2 * h)
        np.testing.assert_allclose(G[:, :, d], fd, atol=1e-3)
    np.testing.assert_allclose(geo.jacobian(theta[:1])[0], G[0])


def test_sample_shapes_ranges_and_law(spec: RobotSpec) -> None:
    geo = GeometricModel(spec)
    theta, f, l = geo.sample(500, np.random.default_rng(1), tension_range_n=(15.0, 200.0))
    assert theta.shape == (500, spec.D) and f.shape == (500, spec.M) and l.shape == (500, spec.M)
    lo, hi = np.array(spec.joint_ranges_rad()).T
    assert np.all(theta >= lo) and np.all(theta <= hi)
    assert f.min() >= 15.0 and f.max() <= 200.0
    np.testing.assert_allclose(l, geo.lengths_mm(theta) - geo.stretch_mm(f))


def test_tau_ref_balances_the_twin_at_rest(plant, spec: RobotSpec) -> None:  # type: ignore[no-untyped-def]
    """tau_ref + G^T f / 1000 = 0 with the true Jacobian and the measured tensions at rest."""
    for theta in inner_targets(spec, 2, 4):
        plant.reset(theta)
        th = plant.true_joint_angles()[None]
        G = RouteProbe(spec).moment_jacobian(th)[0]
        residual = GeometricModel(spec).tau_ref_nm(th)[0] + G.T @ plant.true_tensions_n() / 1000.0
        tau_g = np.abs(GeometricModel(spec).tau_ref_nm(th)[0])
        assert np.all(np.abs(residual) < 0.05 + 0.05 * tau_g), residual  # friction's share


def test_tau_ref_is_minus_gravity_for_the_elbow() -> None:
    spec = load_robot("elbow1")
    forearm = spec.bodies[1]
    theta = np.array([[np.pi / 2]])
    # flexed 90 degrees the load hangs off a horizontal lever: gravity extends (negative torque)
    expected = forearm.mass_kg * 9.81 * abs(forearm.com_m[2])
    np.testing.assert_allclose(GeometricModel(spec).tau_ref_nm(theta)[0, 0], expected, rtol=1e-9)
