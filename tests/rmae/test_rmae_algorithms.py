"""Training, controller, estimators, detector and verifier on the analytic 1-DOF stand-in."""

from __future__ import annotations

import numpy as np
import pytest

from rmae import (
    AnomalyDetector,
    Controller,
    ControlParams,
    EstimateParams,
    Estimator,
    RmaeModel,
    TrainReport,
    estimate_a,
    estimate_a_prime,
    estimate_plain,
    muscle_jacobian,
    predict,
    reinit_length,
)
from tests.rmae import rmae_standin as standin


def _ruptured_states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """True states with #2 slack (f = 0), and readings whose #2 f and l are garbage."""
    theta = rng.uniform(-0.4, 1.4, (n, 1))
    f = rng.uniform(10.0, 150.0, (n, 3))
    f[:, 1] = 0.0
    l = standin.lengths_mm(theta, f)
    f_read, l_read = f.copy(), l.copy()
    f_read[:, 1] = rng.uniform(0.0, 150.0, n)
    l_read[:, 1] = standin.sample(n, rng)[2][:, 1]
    return theta, f, l, f_read, l_read


def test_initial_training_reaches_the_paper_errors(trained: tuple[RmaeModel, TrainReport]) -> None:
    model, report = trained
    assert max(report.errors.values()) < 0.0125, report.errors  # paper: each below about 0.01
    assert report.test_loss[report.best_epoch] == min(report.test_loss)
    assert model.info["best_epoch"] == report.best_epoch


def test_predictions_match_the_stand_in(model: RmaeModel, rng: np.random.Generator) -> None:
    theta, f, l = standin.sample(200, rng)
    l_pred = predict(model, "i", theta_rad=theta, f_n=f).l_mm
    assert np.sqrt(np.mean((l_pred - l) ** 2)) < 1.5  # mm
    assert np.sqrt(np.mean((estimate_plain(model, f, l) - theta) ** 2)) < 0.03
    G = muscle_jacobian(model, theta[:50], f[:50])
    G_true = standin.jacobian_mm_per_rad(theta[:50])
    assert np.median(np.abs(G - G_true)) < 3.0  # mm/rad, moment arms 25-52 mm


def test_controller_reaches_target_with_torque_balance(model: RmaeModel) -> None:
    ctl = Controller(model, k_stiff_n_per_mm=5.0, f_bias_n=10.0)
    for theta_ref in (0.0, 0.5, 1.0):
        res = ctl.solve([theta_ref], [30.0, 30.0, 30.0], [0.5])
        assert res.loss < res.loss_start
        assert abs(res.theta_pred_rad[0] - theta_ref) < 0.02
        G_m = standin.jacobian_mm_per_rad(np.array([theta_ref])) / 1000.0
        assert abs(0.5 + (G_m.T @ res.f_pred_n)[0]) < 0.05  # N·m: τ_ref = −Gᵀf
        np.testing.assert_allclose(res.l_ref_mm, res.l_pred_mm - (res.f_pred_n - 10.0) / 5.0)


def test_controller_with_r_drives_the_ruptured_tension_to_zero(model: RmaeModel) -> None:
    ctl = Controller(model, k_stiff_n_per_mm=5.0, f_bias_n=10.0)
    for theta_ref in (0.0, 0.3, 0.7, 1.0):
        plain = ctl.solve([theta_ref], [30.0, 0.0, 30.0], [-0.5])
        res = ctl.solve([theta_ref], [30.0, 0.0, 30.0], [-0.5], r=[1, 0, 1])
        assert plain.f_pred_n[1] > 5.0  # an extensor torque needs #2 without r ...
        assert abs(res.f_pred_n[1]) < 2.0  # ... and with r the others hold it without #2
        assert abs(res.theta_pred_rad[0] - theta_ref) < 0.03


def test_method_a_prime_recovers_theta_from_garbage_readings(
    model: RmaeModel, rng: np.random.Generator
) -> None:
    theta, _, _, f_read, l_read = _ruptured_states(rng, 40)
    r = [1, 0, 1]
    err = {
        "plain": estimate_plain(model, f_read, l_read) - theta,
        "A": estimate_a(model, f_read, l_read, r, theta + 0.05) - theta,
        "A_prime": estimate_a_prime(model, f_read, l_read, r) - theta,
    }
    rmse = {k: float(np.sqrt(np.mean(v**2))) for k, v in err.items()}
    assert rmse["A_prime"] < 0.03, rmse
    assert rmse["A_prime"] < rmse["A"] < rmse["plain"], rmse


def test_stateful_estimator_keeps_previous_estimate(
    model: RmaeModel, rng: np.random.Generator
) -> None:
    theta = np.linspace(0.2, 0.6, 40)[:, None]  # a slow motion: θ_prev stays close to θ
    f = np.tile([40.0, 0.0, 60.0], (40, 1))
    l = standin.lengths_mm(theta, f)
    l[:, 1] = 12.0  # #2 cut, its length frozen
    est = Estimator(model, "A", r=[1, 0, 1])
    out = np.array([est.estimate(f[i], l[i]) for i in range(40)])
    assert est.theta_prev_rad is not None and np.array_equal(est.theta_prev_rad, out[-1])
    assert np.sqrt(np.mean((out - theta) ** 2)) < 0.06
    est.reset()
    assert est.theta_prev_rad is None


def _detector(model: RmaeModel, rng: np.random.Generator) -> AnomalyDetector:
    det = AnomalyDetector(model)
    _, f, l = standin.sample(60, rng)
    f += rng.normal(0.0, 0.5, f.shape)
    l += rng.normal(0.0, 0.2, l.shape)
    for i in range(60):
        det.add_sample(f[i], l[i])
    return det


def test_detector_flags_exactly_the_corrupted_muscle(
    model: RmaeModel, rng: np.random.Generator
) -> None:
    det = _detector(model, rng)
    assert det.ready and det.n_samples == 50
    _, f, l = standin.sample(8, rng)
    for i in range(8):
        assert not det.check(f[i], l[i]).any
        for j in range(3):
            fc, lc = f[i].copy(), l[i].copy()
            fc[j], lc[j] = 0.0, lc[j] - 60.0  # a cut: no tension, the motor winds in
            flagged = np.flatnonzero(det.check(fc, lc).flagged)
            assert flagged.tolist() == [j]


def test_detector_pause_reset_and_known_ruptures(
    model: RmaeModel, rng: np.random.Generator
) -> None:
    det = _detector(model, rng)
    _, f, l = standin.sample(1, rng)
    fc, lc = f[0].copy(), l[0].copy()
    fc[1], lc[1] = 0.0, lc[1] - 60.0
    det.pause()
    assert not det.check(fc, lc).any and not det.add_sample(f[0], l[0])
    det.resume()
    det.set_rupture([1, 0, 1])
    assert not det.check(fc, lc).flagged[1]
    det.reset()
    assert not det.ready and det.n_samples == 0
    assert np.all(det.distances(fc, lc) == 0.0)


def test_reinit_length_recovers_an_offset_origin(
    model: RmaeModel, rng: np.random.Generator
) -> None:
    theta, f, l = standin.sample(10, rng)
    for i in range(10):
        shifted = l[i].copy()
        shifted[1] += 57.0  # the length origin moved: the reading is 57 mm off
        l_est = reinit_length(model, 1, theta[i], f[i], shifted)
        assert abs(l_est[1] - l[i][1]) < 2.0


def test_controller_tension_floor_at_bias(model: RmaeModel) -> None:
    paper = Controller(model, k_stiff_n_per_mm=5.0, f_bias_n=10.0)
    floor = Controller(model, 5.0, 10.0, ControlParams(tension_floor="bias"))
    for theta_ref in (0.2, 0.8):
        low = paper.solve([theta_ref], [30.0, 30.0, 30.0], [0.2])
        res = floor.solve([theta_ref], [30.0, 30.0, 30.0], [0.2])
        assert res.f_pred_n.min() > low.f_pred_n.min()
        assert res.f_pred_n.min() > 10.0 - 3.0  # held near f_bias, not driven towards 0
        assert abs(res.theta_pred_rad[0] - theta_ref) < 0.02


def test_controller_tension_floor_is_zero_for_a_ruptured_muscle(model: RmaeModel) -> None:
    # w4 = 0 leaves the floor alone to say where the cut wire's planned tension goes
    params = ControlParams(tension_floor="bias", w4=0.0)
    intact = Controller(model, 5.0, 10.0, params)
    broken = Controller(model, 5.0, 10.0, params, r=[1, 0, 1])
    f_cur = [30.0, 0.0, 30.0]
    a = intact.solve([0.5], f_cur, [0.2])
    b = broken.solve([0.5], f_cur, [0.2])
    assert a.f_pred_n[1] > 10.0 - 3.0  # held near f_bias while intact
    assert b.f_pred_n[1] < a.f_pred_n[1] - 3.0  # pulled down once it is cut


def test_controller_refuses_an_unknown_tension_floor() -> None:
    with pytest.raises(ValueError, match="tension_floor"):
        ControlParams(tension_floor="none")
    with pytest.raises(ValueError, match="tension_bound"):
        ControlParams(tension_bound="zero")


def test_controller_tension_bound_lifts_the_plan_towards_f_bias(model: RmaeModel) -> None:
    # f_bias 30 N: the paper's w1‖f‖ plans 8–16 N on this stand-in, under what could be held
    paper = Controller(model, k_stiff_n_per_mm=5.0, f_bias_n=30.0)
    bound = Controller(model, 5.0, 30.0, ControlParams(tension_bound="bias"))
    for theta_ref in (0.2, 0.5, 0.8):
        low = paper.solve([theta_ref], [30.0, 30.0, 30.0], [0.2])
        res = bound.solve([theta_ref], [30.0, 30.0, 30.0], [0.2])
        assert low.f_pred_n.max() < 30.0 - 10.0
        assert res.f_pred_n.min() > low.f_pred_n.max() + 5.0
        assert abs(res.theta_pred_rad[0] - theta_ref) < 0.02
    # a ruptured muscle is not bound: w4 still takes its planned tension to ~0. (Where the two
    # intact muscles cannot balance the torque at f_bias or more, here at θ_ref = 0.2 with f_bias
    # 30 N, the bound and w4 trade: the cut muscle's plan then keeps ~14 N.)
    # (At θ_ref = 0.8 the stand-in's model, as some CPUs' float kernels train it, leaves the
    # search in a basin that plans ~15 N on every muscle; the postures below are clear of it.)
    cut = Controller(model, 5.0, 30.0, ControlParams(tension_bound="bias"), r=[1, 0, 1])
    for theta_ref in (0.35, 0.5, 0.65):
        res = cut.solve([theta_ref], [30.0, 0.0, 30.0], [0.2])
        assert abs(res.f_pred_n[1]) < 2.0 and abs(res.theta_pred_rad[0] - theta_ref) < 0.02


def test_a_prime_substituted_start_recovers_theta_from_a_wound_up_motor(
    model: RmaeModel, rng: np.random.Generator
) -> None:
    # a cut wire's motor winds under f_bias to its over-wind stop: the length reads far off.
    # (This stand-in model, trained on the whole range, finds θ from either start; where the
    # raw reading's start fails on a relearned model: tests/estimator/test_a_prime_start.py.)
    theta, _, _, f_read, l_read = _ruptured_states(rng, 40)
    f_read[:, 1] = 0.0
    l_read[:, 1] = -160.0
    sub = EstimateParams(a_prime_start="substituted")
    prev = theta + rng.normal(0.0, 0.05, theta.shape)  # the previous frame's estimate, ~3° off
    err = estimate_a_prime(model, f_read, l_read, [1, 0, 1], sub, prev) - theta
    assert float(np.sqrt(np.mean(err**2))) < 0.03


def test_a_prime_start_changes_nothing_without_a_rupture(
    model: RmaeModel, rng: np.random.Generator
) -> None:
    theta, f, l = standin.sample(20, rng)
    sub = EstimateParams(a_prime_start="substituted")
    same = estimate_a_prime(model, f, l, [1, 1, 1], sub, theta + 0.3)
    np.testing.assert_array_equal(same, estimate_a_prime(model, f, l, [1, 1, 1]))
    with pytest.raises(ValueError, match="a_prime_start"):
        EstimateParams(a_prime_start="previous")
