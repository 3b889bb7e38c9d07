"""Method A' at a set rate while nothing is ruptured, method A (the plain estimate) between (the
paper's A at 100 Hz and A' at 10 Hz); with a muscle cut, A' on every frame. On a relearned elbow1
model (#2 cut) and the twin."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import rmae.estimator as estimator_module
from rmae import EstimateParams, Estimator, RmaeModel, estimate_a
from schemas.robots import load_robot

MODEL = Path(__file__).parent / "data" / "elbow1_relearned_r101.rmae"
R = np.array([1, 0, 1], np.float32)
INTACT = np.ones(3, np.float32)


@pytest.fixture(scope="module")
def model() -> RmaeModel:
    spec = load_robot("elbow1")
    return RmaeModel.load(MODEL, expect_robot="elbow1", expect_dims=(spec.D, spec.M))


def _frames(n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    f = np.array([30.0, 0.0, 30.0]) + rng.normal(0, 1.0, (n, 3))
    l = np.array([5.0, -100.0, -3.0]) + rng.normal(0, 0.2, (n, 3))
    return f, l


def _count_a_prime(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    calls: list[float] = []
    real = estimator_module.estimate_a_prime

    def counted(*args: object, **kw: object) -> np.ndarray:
        calls.append(1.0)
        return real(*args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(estimator_module, "estimate_a_prime", counted)
    return calls


def test_a_prime_runs_once_per_period_and_a_between(
    model: RmaeModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = _count_a_prime(monkeypatch)
    est = Estimator(model, "A_prime", r=INTACT, params=EstimateParams(a_prime_period_s=0.1))
    f, l = _frames(30)
    prev = None
    for k in range(30):  # 0.3 s of 100 Hz frames: A' at 0.0, 0.1 and 0.2 s
        th = est.estimate(f[k], l[k], t_s=k * 0.01)
        if k % 10:
            # a frame between: exactly method A from the previous estimate
            np.testing.assert_allclose(th, estimate_a(model, f[k], l[k], INTACT, prev), atol=1e-6)
        prev = th
    assert len(calls) == 3


def test_a_prime_again_at_once_after_a_reset_a_new_model_or_time_going_back(
    model: RmaeModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = _count_a_prime(monkeypatch)
    est = Estimator(model, "A_prime", r=INTACT, params=EstimateParams(a_prime_period_s=0.1))
    f, l = _frames(6)
    est.estimate(f[0], l[0], t_s=1.00)
    est.estimate(f[1], l[1], t_s=1.01)
    assert len(calls) == 1
    est.reset()  # a new rupture state
    est.estimate(f[2], l[2], t_s=1.02)
    est.set_model(model)
    est.estimate(f[3], l[3], t_s=1.03)
    est.estimate(f[4], l[4], t_s=0.50)  # a restarted plant's clock
    assert len(calls) == 4


def test_period_zero_and_no_time_keep_a_prime_on_every_frame(
    model: RmaeModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = _count_a_prime(monkeypatch)
    every = Estimator(model, "A_prime", r=R)
    timeless = Estimator(model, "A_prime", r=R, params=EstimateParams(a_prime_period_s=0.1))
    f, l = _frames(5)
    for k in range(5):
        every.estimate(f[k], l[k], t_s=k * 0.01)
        timeless.estimate(f[k], l[k])
    assert len(calls) == 10
    with pytest.raises(ValueError, match="a_prime_period_s"):
        EstimateParams(a_prime_period_s=-1.0)


def test_with_a_muscle_cut_every_frame_gets_a_prime(
    model: RmaeModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    # with a muscle cut, method A between A' frames tracked θ three times worse on the twin
    # (docs/system.md, "Measured behind the defaults")
    calls = _count_a_prime(monkeypatch)
    est = Estimator(model, "A_prime", r=INTACT, params=EstimateParams(a_prime_period_s=0.1))
    f, l = _frames(20)
    for k in range(10):
        est.estimate(f[k], l[k], t_s=k * 0.01)
    assert len(calls) == 1
    est.set_rupture(R)
    for k in range(10, 20):
        est.estimate(f[k], l[k], t_s=k * 0.01)
    assert len(calls) == 11
