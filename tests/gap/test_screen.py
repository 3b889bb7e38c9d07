"""The screen's replay-free columns for sensor-only effects agree with replays of the twin."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.robots import load_robot
from sim_plant.effects import make_effect
from sim_plant.gap import screen as sc
from sim_plant.gap.engine import EngineConfig, TwinEngine
from sim_plant.gap.excitation import ExcitationConfig
from sim_plant.gap.record import record
from sim_plant.gap.select import Candidate

SHORT = ExcitationConfig(trajectories=3, moves_per_trajectory=2)


@pytest.fixture(scope="module")
def engine() -> TwinEngine:
    spec = load_robot("elbow1")
    m = record(spec, [], seed=5, config=SHORT)
    sigma = np.full(spec.D + 2 * spec.M, 0.05)
    return TwinEngine(spec, m, sigma, [0, 1], [2], EngineConfig(screen_trajectories=1))


@pytest.mark.parametrize(
    ("cand", "min_corr"),
    [(Candidate("loadcell_bias", 2), 0.999), (Candidate("loadcell_gain", 1), 0.999),
     (Candidate("sensor_delay"), 0.97)],
)  # fmt: skip
def test_sensor_columns_match_a_replayed_secant(engine, cand, min_corr) -> None:
    base = engine.baseline()
    b = engine._screen_base(base)
    i = None if cand.muscle is None else engine.spec.muscle_index(cand.muscle)
    analytic = sc.sensor_columns(b, cand, i)[:, 0]
    trajs = engine.screen_trajs

    def res(vals: dict[str, float]) -> np.ndarray:
        return engine.residual((cand,), {cand.key: vals}, trajs)

    n0 = engine.evaluations  # no refinement: the comparison wants the probe's own secant
    replayed = sc.secant_columns(cand, b.r0, res, refine_ratio=np.inf)[:, 0]
    assert engine.evaluations == n0 + 1
    corr = analytic @ replayed / np.linalg.norm(analytic) / np.linalg.norm(replayed)
    assert corr >= min_corr
    assert abs(np.linalg.norm(analytic) / np.linalg.norm(replayed) - 1.0) < 0.1
    # and the screen itself costs no replay for them
    n1 = engine.evaluations
    assert engine.screen(base, cand).replays == 0 and engine.evaluations == n1


def test_a_probe_far_past_the_optimum_is_refined_at_half_the_step() -> None:
    cand = Candidate("wrap_radius")  # probe scale 1.2 from nominal 1.0
    y = np.linspace(-1.0, 1.0, 50)
    calls: list[float] = []

    def residual(vals: dict[str, float]) -> np.ndarray:
        s = vals["scale"]
        calls.append(s)
        return y * (10.0 * (s - 1.0) - 1.0) + 400.0 * max(s - 1.15, 0.0) ** 2  # steep past 1.15

    r0 = residual({"scale": 1.0})
    col = sc.secant_columns(cand, r0, residual)
    assert calls[1:] == [1.2, pytest.approx(1.1)]
    chi2, est = sc.linear_step(cand, r0, col)
    assert abs(est["scale"] - 1.1) < 0.01 and chi2 < 1e-6 * float(r0 @ r0)
    # a mild probe costs no second replay
    calls.clear()
    sc.secant_columns(cand, r0, lambda v: residual({"scale": 1.0 + (v["scale"] - 1.0) / 4}))
    assert len(calls) == 1


def test_a_step_far_past_its_probe_is_checked_by_a_replay_there() -> None:
    point = Candidate("attachment_offset", 1, "point", 2)  # probed 5 mm along each axis
    assert sc.extrapolates(point, {"dx_mm": 4.0, "dy_mm": 0.0, "dz_mm": -15.0})
    assert not sc.extrapolates(point, {"dx_mm": 4.0, "dy_mm": -3.0, "dz_mm": 7.0})
    spec = load_robot("elbow1")
    moved = make_effect("attachment_offset", muscle=1, point=2, dx_mm=4.0, dz_mm=-15.0)
    m = record(spec, [moved], seed=5, config=SHORT)
    sigma = np.full(spec.D + 2 * spec.M, 0.05)
    screened = {}
    for check in (False, True):
        cfg = EngineConfig(screen_trajectories=1, check_extrapolation=check)
        eng = TwinEngine(spec, m, sigma, [0, 1], [2], cfg)
        screened[check] = eng.screen(eng.baseline(), point)
    plain, checked = screened[False], screened[True]
    assert plain.estimate == checked.estimate and sc.extrapolates(point, plain.estimate)
    assert checked.replays == plain.replays + 1
    # the replay at the step did better than the line predicted: that is what ranks
    assert checked.chi2 < plain.chi2


def test_no_joint_refit_after_a_new_candidate_its_own_fit_left_at_nominal() -> None:
    spec = load_robot("elbow1")
    m = record(spec, [make_effect("payload_mass", mass_kg=0.3)], seed=5, config=SHORT)
    sigma = np.full(spec.D + 2 * spec.M, 0.05)
    payload, bias = Candidate("payload_mass"), Candidate("loadcell_bias", 2)
    out = {}
    for skip in (False, True):
        eng = TwinEngine(spec, m, sigma, [0, 1], [2], EngineConfig(skip_idle_refit=skip))
        warm = eng.fit((payload,), None)
        n0 = eng.evaluations
        res = eng.fit((payload, bias), warm)
        out[skip] = (res, eng.evaluations - n0, warm)
    (plain, n_plain, _), (skipped, n_skipped, warm) = out[False], out[True]
    # no bias is hidden: either way the trial is rejected as indistinguishable from nominal
    assert {"loadcell_bias#2.bias_n"} <= set(plain.insignificant) & set(skipped.insignificant)
    # the accepted payload stays where its own fit put it, with that fit's interval
    assert skipped.params["payload_mass"] == warm.params["payload_mass"]
    assert skipped.ci["payload_mass"] == warm.ci["payload_mass"]
    assert n_skipped < n_plain
