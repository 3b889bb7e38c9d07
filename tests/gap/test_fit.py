"""The multi-start sysid wrapper on residuals with a known answer."""

import numpy as np

from sim_plant.gap.fit import FreeParam, fit


def test_recovers_a_decay_rate_and_gain_with_a_finite_ci() -> None:
    rng = np.random.default_rng(0)
    t = np.linspace(0, 5, 400)
    y = 3.0 * np.exp(-0.7 * t) + rng.normal(scale=0.01, size=t.size)

    def residual(p: np.ndarray) -> np.ndarray:
        return (p[0] * np.exp(-p[1] * t) - y) / 0.01

    free = [FreeParam("decay", "gain", 0.1, 10.0, 1.0), FreeParam("decay", "rate", 0.01, 5.0, 1.0)]
    out = fit(free, residual, [np.array([1.0, 2.0]), np.array([5.0, 0.1])])
    np.testing.assert_allclose(out.values, [3.0, 0.7], rtol=0.01)
    assert np.all(np.isfinite(out.ci)) and np.all(out.ci < 0.05)
    assert out.at_bound == []
    assert abs(out.cost / out.n_res - 1.0) < 0.2


def test_multi_start_escapes_a_local_minimum() -> None:
    t = np.linspace(0, 10, 300)
    y = np.sin(2.3 * t)

    def residual(p: np.ndarray) -> np.ndarray:
        return np.sin(p[0] * t) - y

    free = [FreeParam("osc", "freq", 0.1, 4.0, 1.0)]
    single = fit(free, residual, [np.array([0.8])])
    multi = fit(free, residual, [np.array([0.8]), np.array([2.0]), np.array([3.5])])
    assert abs(multi.values[0] - 2.3) < 1e-3
    assert multi.cost < single.cost


def test_fit_pinned_at_a_bound_is_flagged() -> None:
    def residual(p: np.ndarray) -> np.ndarray:
        return np.array([p[0] - 20.0, 0.1])

    free = [FreeParam("x", "v", 0.0, 10.0, 1.0)]
    out = fit(free, residual, [np.array([5.0])])
    assert out.at_bound == ["x.v"]


def test_a_start_at_the_noise_ends_the_multi_start() -> None:
    rng = np.random.default_rng(1)
    t = np.linspace(0, 5, 400)
    y = 3.0 * np.exp(-0.7 * t) + rng.normal(scale=0.01, size=t.size)
    calls = []

    def residual(p: np.ndarray) -> np.ndarray:
        calls.append(p.copy())
        return (p[0] * np.exp(-p[1] * t) - y) / 0.01

    free = [FreeParam("decay", "gain", 0.1, 10.0, 1.0), FreeParam("decay", "rate", 0.01, 5.0, 1.0)]
    starts = [np.array([2.5, 0.8]), np.array([5.0, 0.1])]
    every = fit(free, residual, starts)
    n_every = len(calls)
    calls.clear()
    enough = fit(free, residual, starts, enough_chi2n=1.2)
    assert every.starts_tried == 2 and enough.starts_tried == 1
    assert len(calls) < n_every
    np.testing.assert_allclose(enough.values, every.values, rtol=1e-3)
    # a start that ends above the noise (too few iterations from far off) does not stop it
    far_then_near = [np.array([0.2, 4.5]), np.array([2.5, 0.8])]
    far = fit(free, residual, far_then_near, max_iters=2, budget_per_start=6, enough_chi2n=1.2)
    assert far.starts_tried == 2
