"""Bad input at every public entry point is refused with RmaeInputError, never acted on."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from rmae import (
    AnomalyDetector,
    Controller,
    Estimator,
    InitParams,
    OnlineLearner,
    OnlineParams,
    RmaeInputError,
    RmaeModel,
    decode,
    encode,
    estimate_a,
    estimate_a_prime,
    estimate_plain,
    muscle_jacobian,
    predict,
    reinit_length,
    train_initial,
)

NAN3 = [1.0, np.nan, 1.0]


def _cases(m: RmaeModel) -> list[Callable[[], object]]:
    ctl = Controller(m, 5.0, 15.0)
    det = AnomalyDetector(m)
    lrn = OnlineLearner(m)
    f, l, th = [20.0, 20.0, 20.0], [0.0, 1.0, 2.0], [0.5]
    return [
        lambda: predict(m, "iv", theta_rad=th, f_n=f),
        lambda: predict(m, "i", theta_rad=[0.1, 0.2], f_n=f),
        lambda: predict(m, "ii", f_n=NAN3, l_mm=l),
        lambda: encode(m, "iii", theta_rad=th, l_mm=[1.0, 2.0]),
        lambda: decode(m, [0.0, 0.0]),
        lambda: muscle_jacobian(m, th, f, dtheta_rad=0.0),
        lambda: ctl.solve(th, f, [np.inf]),
        lambda: ctl.solve(th, f, [0.0], r=[1, 0.5, 1]),
        lambda: ctl.solve([[0.1], [0.2]], [f], [[0.0], [0.0]]),
        lambda: Controller(m, -1.0, 15.0),
        lambda: estimate_plain(m, f, "abc"),
        lambda: estimate_a(m, f, l, [1, 0, 1], [np.nan]),
        lambda: estimate_a_prime(m, f, l, [1, 1]),
        lambda: Estimator(m, "B"),
        lambda: Estimator(m, "A", r=[0, 0, 0]),
        lambda: Estimator(m, "plain").estimate([f, f], [l, l]),
        lambda: det.add_sample(NAN3, l),
        lambda: det.check(f, [[0.0, 0.0, 0.0]] * 2),
        lambda: lrn.observe([np.nan], f, l),
        lambda: lrn.add_sample(th, f, [1.0]),
        lambda: reinit_length(m, 3, th, f, l),
        lambda: reinit_length(m, 1, th, f, NAN3),
        lambda: OnlineParams(n_thre=5, n_data=10),
        lambda: train_initial("x", 1, 3, lambda n, rng: (np.zeros((n, 1)),) * 3, InitParams()),
    ]


@pytest.mark.parametrize("k", range(24))
def test_bad_input_is_refused(k: int) -> None:
    m = RmaeModel.new("elbow1", 1, 3, seed=0)
    before = m.net.flat.copy()
    with pytest.raises(RmaeInputError):
        _cases(m)[k]()
    np.testing.assert_array_equal(m.net.flat, before)  # nothing was acted on


@pytest.mark.parametrize(
    "kwargs",
    [{"lr": 0.0}, {"lr": -1e-3}, {"lr": float("nan")}, {"lr": 2.0}, {"epochs": 0}, {"n_data": 0}],
)
def test_bad_online_params_are_refused(kwargs: dict) -> None:
    with pytest.raises(RmaeInputError):
        OnlineParams(**kwargs)


@pytest.mark.parametrize("variant", ["i", "ii", "iii"])
def test_one_frame_path_refuses_every_non_finite_value_and_matches_the_batch_path(variant):
    # one numpy frame takes the fast path (finiteness read off the first layer's product);
    # a bad value at any position must still be refused by name
    m = RmaeModel.new("arm5", 5, 10, seed=0)
    rng = np.random.default_rng(0)
    parts = {"theta_rad": rng.uniform(-0.5, 0.5, 5), "f_n": rng.uniform(10, 50, 10),
             "l_mm": rng.uniform(100, 200, 10)}  # fmt: skip
    given = {"i": ("theta_rad", "f_n"), "ii": ("f_n", "l_mm"), "iii": ("theta_rad", "l_mm")}
    good = {k: parts[k] for k in given[variant]}
    one = predict(m, variant, **good)
    batch = predict(m, variant, **{k: v[None] for k, v in good.items()})
    for a, b in ((one.theta_rad, batch.theta_rad), (one.f_n, batch.f_n), (one.l_mm, batch.l_mm)):
        assert a.shape == b.shape[1:] and a.dtype == np.float64
        np.testing.assert_allclose(a, b[0], rtol=1e-5, atol=1e-4)
    for name in given[variant]:
        for i in range(len(good[name])):
            for bad in (np.nan, np.inf, -np.inf):
                arr = good[name].copy()
                arr[i] = bad
                with pytest.raises(RmaeInputError, match=name):
                    predict(m, variant, **{**good, name: arr})
