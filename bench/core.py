"""The RMAE core figures of one robot: fast paths from rmae/ against the naive torch baseline.

Inputs are realistic frames from the robot's geometric model (θ, f, l, τ_ref); the model is
trained briefly from the same geometric model (timings do not depend on the weights' values, but
the z-searches should walk a realistic loss surface). Each figure rotates through a pool of frames
so no call sees the same input twice in a row. Besides the timings, every figure checks that the
fast path and the baseline computed the same thing on fresh inputs (``agreement``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from itertools import count
from typing import Any

import numpy as np

from bench.naive import NaiveDetector, NaiveOnline, NaiveRmae
from bench.timing import Samples, time_calls
from rmae import (
    AnomalyDetector,
    Controller,
    InitParams,
    OnlineLearner,
    RmaeModel,
    estimate_a,
    estimate_a_prime,
    predict,
    train_initial,
    units,
)
from rmae.params import ControlParams, DetectParams, EstimateParams, OnlineParams, ZSearchParams
from robot.geometry import GeometricModel
from schemas.robot import RobotSpec
from schemas.robots import load_robot

# the paper ruptures #2 on the elbow and #9 on the arm
RUPTURED = {"elbow1": 2, "arm5": 9}
POOL = 64


@dataclass
class Setup:
    spec: RobotSpec
    model: RmaeModel
    theta: np.ndarray  # (POOL, D) rad
    f: np.ndarray  # (POOL, M) N
    l: np.ndarray  # (POOL, M) mm
    tau: np.ndarray  # (POOL, D) N·m
    r: np.ndarray  # (M,) one muscle ruptured


@dataclass(frozen=True)
class Plan:
    """How much to measure: warm-up calls, timed calls, and a time cap for the slow baselines."""

    warmup: int = 20
    repeats: int = 300
    baseline_budget_s: float | None = 10.0
    train_epochs: int = 5


@dataclass
class Measured:
    fast: Samples
    baseline: Samples | None
    agreement: float | None  # max |fast − baseline| over fresh inputs, in the output's units
    # the fast path run with the paper's exact procedure, where the default adds to it
    paper_variant: Samples | None = None


def paper_search() -> ZSearchParams:
    """The paper's z-update loop: only the N_batch candidates along −g/|g| (no extra ones)."""
    if "gauss_newton" in {f.name for f in fields(ZSearchParams)}:
        return replace(ZSearchParams(), gauss_newton=False)
    return ZSearchParams()


def make_setup(robot: str, seed: int = 0, train_epochs: int = 5) -> Setup:
    """The robot, a briefly trained model and a pool of geometric-model frames."""
    spec = load_robot(robot)
    geo = GeometricModel(spec)
    params = InitParams(n_samples=2000, epochs=train_epochs)
    model, _ = train_initial(robot, spec.D, spec.M, geo.sample, params, seed, show_bar=False)
    theta, f, l = geo.sample(POOL, np.random.default_rng(seed + 1))
    r = np.ones(spec.M)
    r[spec.muscle_index(RUPTURED.get(robot, spec.rupturable[0]))] = 0.0
    return Setup(spec, model, theta, f, l, geo.tau_ref_nm(theta), r)


def _rotating(fn: Callable[[int], object]) -> Callable[[], object]:
    it = count()
    return lambda: fn(next(it) % POOL)


def _pair(
    fast: Callable[[int], object],
    base: Callable[[int], object],
    plan: Plan,
    agree: float,
    factor: int = 1,
) -> Measured:
    """Times ``fast`` and ``base`` over the frame pool; ``factor`` scales the repeat count."""
    n = plan.repeats * factor
    return Measured(
        time_calls(_rotating(fast), plan.warmup, n),
        time_calls(_rotating(base), plan.warmup, n, plan.baseline_budget_s),
        agree,
    )


def _max_diff(pairs: list[tuple[np.ndarray, np.ndarray]]) -> float:
    return float(max(np.max(np.abs(np.asarray(a) - np.asarray(b))) for a, b in pairs))


def inference(s: Setup, plan: Plan) -> Measured:
    """One h_dec(h_enc,ii(f, l)) through the public API, physical units in and out."""
    m, naive = s.model, NaiveRmae(s.model)

    def fast_net(i: int) -> np.ndarray:
        p = predict(m, "ii", f_n=s.f[i], l_mm=s.l[i])
        return np.concatenate(units.state_to_net(p.theta_rad, p.f_n, p.l_mm))

    def fast(i: int) -> object:
        return predict(m, "ii", f_n=s.f[i], l_mm=s.l[i])

    def base(i: int) -> object:
        return naive.predict_ii(s.f[i], s.l[i])

    agree = _max_diff([(fast_net(i), naive.predict_ii(s.f[i], s.l[i])[0]) for i in range(8)])
    return _pair(fast, base, plan, agree, factor=10)


def _filled_learner(s: Setup, model: RmaeModel, seed: int) -> tuple[OnlineLearner, NaiveOnline]:
    """A learner and its baseline twin holding the same N_thre samples, before any update."""
    p = OnlineParams()
    fast = OnlineLearner(model, p, seed=seed)
    base = NaiveOnline(NaiveRmae(model), p, np.ones(s.spec.M), seed)
    for i in range(p.n_thre):
        fast.add_sample(s.theta[i], s.f[i], s.l[i])
        base.add(s.theta[i], s.f[i], s.l[i])
    return fast, base


def online_update(s: Setup, plan: Plan) -> Measured:
    """One whole online update: 3 × (N_data + 2) rows, N_epoch epochs of minibatches, Adam."""
    k = OnlineParams().n_thre
    fast, base = _filled_learner(s, s.model.copy(), seed=3)
    fast.add_sample(s.theta[k], s.f[k], s.l[k])  # the first update
    base.add(s.theta[k], s.f[k], s.l[k])
    base.update()
    agree = _max_diff([(fast.model.net.flat, base.flat_weights())])
    return Measured(
        time_calls(fast.update, plan.warmup, plan.repeats),
        time_calls(base.update, plan.warmup, plan.repeats, plan.baseline_budget_s),
        agree,
    )


def controller(s: Setup, plan: Plan) -> Measured:
    """One L'_control solve (G, τ_ref term, w4 term for the ruptured muscle) to l_ref.

    Timed with the controller's defaults (what the service runs); the baseline runs the paper's
    procedure, and the agreement compares it with the fast path set to that same procedure.
    """
    spec, p = s.spec, ControlParams(search=paper_search())
    ctl = Controller.from_spec(s.model, spec, r=s.r)
    ctl_paper = Controller.from_spec(s.model, spec, r=s.r, params=p)
    naive = NaiveRmae(s.model)
    k, fb = spec.control.k_stiff_n_per_mm, spec.control.f_bias_n

    def fast(i: int) -> np.ndarray:
        return ctl.solve(s.theta[i], s.f[i], s.tau[i]).l_ref_mm

    def paper(i: int) -> np.ndarray:
        return ctl_paper.solve(s.theta[i], s.f[i], s.tau[i]).l_ref_mm

    def base(i: int) -> np.ndarray:
        return naive.control(s.theta[i], s.f[i], s.tau[i], s.r, k, fb, p)

    agree = _max_diff([(paper(i), base(i)) for i in range(8)])
    out = _pair(fast, base, plan, agree)
    out.paper_variant = time_calls(_rotating(paper), plan.warmup, plan.repeats)
    return out


def estimator_a(s: Setup, plan: Plan) -> Measured:
    m, naive = s.model, NaiveRmae(s.model)
    prev = np.roll(s.theta, 1, axis=0)  # the previous frame's angle as θ_est,prev

    def fast(i: int) -> np.ndarray:
        return estimate_a(m, s.f[i], s.l[i], s.r, prev[i])

    def base(i: int) -> np.ndarray:
        return naive.estimate_a(s.f[i], s.l[i], s.r, prev[i])

    agree = _max_diff([(fast(i), base(i)) for i in range(8)])
    return _pair(fast, base, plan, agree, factor=10)


def estimator_a_prime(s: Setup, plan: Plan) -> Measured:
    """Method A' with the defaults, against the paper's procedure (see ``controller``)."""
    m, naive, p = s.model, NaiveRmae(s.model), EstimateParams(search=paper_search())

    def fast(i: int) -> np.ndarray:
        return estimate_a_prime(m, s.f[i], s.l[i], s.r)

    def paper(i: int) -> np.ndarray:
        return estimate_a_prime(m, s.f[i], s.l[i], s.r, p)

    def base(i: int) -> np.ndarray:
        return naive.estimate_a_prime(s.f[i], s.l[i], s.r, p)

    agree = _max_diff([(paper(i), base(i)) for i in range(8)])
    out = _pair(fast, base, plan, agree)
    out.paper_variant = time_calls(_rotating(paper), plan.warmup, plan.repeats)
    return out


def _detectors(s: Setup) -> tuple[AnomalyDetector, NaiveDetector]:
    p = DetectParams()
    det = AnomalyDetector(s.model, p)
    for i in range(p.n_data):
        det.add_sample(s.f[i], s.l[i])
    base = NaiveDetector(NaiveRmae(s.model), p)
    base.rebuild(s.f[: p.n_data], s.l[: p.n_data])
    return det, base


def detector_frame(s: Setup, plan: Plan) -> Measured:
    det, base = _detectors(s)

    def fast(i: int) -> np.ndarray:
        return det.check(s.f[i], s.l[i]).d

    def slow(i: int) -> np.ndarray:
        return base.distances(s.f[i], s.l[i])

    agree = _max_diff([(fast(i), slow(i)) for i in range(8)])
    return _pair(fast, slow, plan, agree, factor=10)


def detector_rebuild(s: Setup, plan: Plan) -> Measured:
    """The rebuild at every new sample: errors of the 50 samples, per-muscle μ and Σ⁻¹."""
    det, base = _detectors(s)
    n = DetectParams().n_data
    fs, ls = s.f[:n], s.l[:n]
    # both models were built from the same 50 samples: compare them on frames they never saw
    agree = _max_diff(
        [(det.check(s.f[i], s.l[i]).d, base.distances(s.f[i], s.l[i])) for i in range(n, POOL)]
    )
    return Measured(
        time_calls(det.rebuild, plan.warmup, plan.repeats),
        time_calls(lambda: base.rebuild(fs, ls), plan.warmup, plan.repeats, plan.baseline_budget_s),
        agree,
    )


FIGURES: dict[str, tuple[Callable[[Setup, Plan], Measured], float]] = {
    # name in bench.json -> (measurement, unit per second)
    "inference_us": (inference, 1e6),
    "online_update_ms": (online_update, 1e3),
    "controller_solve_ms": (controller, 1e3),
    "estimator_a_us": (estimator_a, 1e6),
    "estimator_a_prime_us": (estimator_a_prime, 1e6),
    "detector_frame_us": (detector_frame, 1e6),
    "detector_rebuild_ms": (detector_rebuild, 1e3),
}


def weights_info(model: RmaeModel) -> dict[str, Any]:
    return {
        "n_weights": int(model.net.flat.size),
        "weights_bytes": model.weights_nbytes(),
        "blob_bytes": len(model.to_bytes()),
        "layer_sizes": list(model.net.sizes),
    }
