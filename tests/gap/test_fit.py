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
