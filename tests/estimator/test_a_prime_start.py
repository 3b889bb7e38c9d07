"""A' on a relearned elbow1 model while the cut #2's motor winds to its stop, on the real twin.

The model file was taken from a system run (rupture (a) of #2, 120 s of relearning with r). From
the raw reading of the wound-up motor (l₂ ≈ −160 mm) the paper's start lands in another basin of
L_estimate; the start with method A's substitution does not.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rmae import Controller, EstimateParams, Estimator, RmaeModel
from robot.geometry import GeometricModel
from schemas.robots import load_robot
from sim_plant.plant import NoiseSpec, SimPlant

MODEL = Path(__file__).parent / "data" / "elbow1_relearned_r101.rmae"


def _errors(starts: tuple[str, ...]) -> dict[str, np.ndarray]:
    spec = load_robot("elbow1")
    model = RmaeModel.load(MODEL, expect_robot="elbow1", expect_dims=(spec.D, spec.M))
    r = np.array([1, 0, 1], np.float32)
    plant = SimPlant(spec, noise=NoiseSpec(theta_rad=1e-3, tension_n=0.3, length_mm=0.05), seed=3)
    plant.rupture(2, "a")
    geo = GeometricModel(spec)
    ctl = Controller.from_spec(model, spec, r=r)
    est = {
        s: Estimator(model, "A_prime", r=r, params=EstimateParams(a_prime_start=s)) for s in starts
    }
    err: dict[str, list[float]] = {s: [] for s in starts}
    reading = plant.read()
    lo, hi = spec.joint_ranges_rad()[0]
    for theta_ref in np.random.default_rng(7).uniform(
        lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo), 8
    ):
        res = ctl.solve([theta_ref], reading.tension_n, geo.tau_ref_nm(np.array([[theta_ref]]))[0])
        start = plant.l_ref_mm
        for k in range(1, 251):
            plant.set_length_command(start + (res.l_ref_mm - start) * min(1.0, k / 150))
            reading = plant.advance_period()
            true = plant.true_joint_angles()
            for s, e in est.items():
                err[s].append(
                    float(np.abs(e.estimate(reading.tension_n, reading.length_mm) - true)[0])
                )
    assert reading.length_mm[1] < -100.0, "the cut wire's motor should have wound far off"
    return {s: np.array(v) for s, v in err.items()}


def test_substituted_start_tracks_theta_where_the_reading_start_does_not() -> None:
    # measured when the file was taken: p99 of |θ error| 0.118 rad (reading) vs 0.040
    # (substituted), worst frame 0.55 vs 0.053, mean 0.029 vs 0.013
    err = _errors(("reading", "substituted"))
    p99 = {s: float(np.percentile(v, 99)) for s, v in err.items()}
    assert p99["substituted"] < 0.06, p99
    assert p99["substituted"] < 0.5 * p99["reading"], p99
    assert err["substituted"].mean() < err["reading"].mean()
