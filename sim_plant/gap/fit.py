"""Multi-start bounded least squares through mujoco.sysid, with confidence intervals.

The residual is any function of physical parameter values; here the optimiser works on values
divided by a per-parameter scale so that one finite-difference step fits every parameter (a step
of 1e-8 N on a friction simulated by a constraint solver measures nothing but round-off).
"""

from __future__ import annotations

import io
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

logging.getLogger("absl").setLevel(logging.ERROR)

from mujoco import sysid  # noqa: E402  - after silencing its per-fit log tables

Residual = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class FreeParam:
    """One fitted parameter: ``key`` is the candidate (``effect#muscle``), ``name`` its field."""

    key: str
    name: str
    lo: float
    hi: float
    scale: float
    nominal: float = 0.0

    @property
    def label(self) -> str:
        return f"{self.key}.{self.name}"


@dataclass
class FitOutput:
    values: np.ndarray
    cost: float  # sum of squared residuals at the optimum
    ci: np.ndarray  # 95 % half-widths, inf where not identifiable
    at_bound: list[str]
    n_res: int
    starts_tried: int


def _pdict(free: Sequence[FreeParam], x0: np.ndarray) -> sysid.ParameterDict:
    pd = sysid.ParameterDict()
    for p, v in zip(free, x0, strict=True):
        pd.add(sysid.Parameter(p.label, v / p.scale, p.lo / p.scale, p.hi / p.scale))
    return pd


class _OutOfBudgetError(Exception):
    pass


class _Tracked:
    """The residual as the optimiser sees it: counts evaluations, remembers the best point."""

    def __init__(self, free: Sequence[FreeParam], residual: Residual, budget: int) -> None:
        self.scale = np.array([p.scale for p in free])
        self.residual, self.budget, self.used = residual, budget, 0
        self.best_x: np.ndarray | None = None
        self.best_cost = math.inf

    def one(self, x_norm: np.ndarray) -> np.ndarray:
        if self.used >= self.budget:
            raise _OutOfBudgetError
        self.used += 1
        x = x_norm * self.scale
        r = self.residual(x)
        cost = float(r @ r)
        if cost < self.best_cost:
            self.best_x, self.best_cost = x.copy(), cost
        return r

    def __call__(
        self, x: np.ndarray, _params: sysid.ParameterDict
    ) -> tuple[list[np.ndarray], None, None]:
        if x.ndim == 1:
            return [self.one(x)], None, None
        return [np.stack([self.one(x[:, i]) for i in range(x.shape[1])], axis=1)], None, None


def _jacobian(
    free: Sequence[FreeParam], residual: Residual, x: np.ndarray, r0: np.ndarray, rel_step: float
) -> np.ndarray:
    """Forward differences in physical units, stepping inward from a bound."""
    J = np.zeros((r0.size, len(free)))
    for i, p in enumerate(free):
        h = rel_step * p.scale
        if x[i] + h > p.hi:
            h = -h
        xi = x.copy()
        xi[i] += h
        J[:, i] = (residual(xi) - r0) / h
    return J


def fit(
    free: Sequence[FreeParam],
    residual: Residual,
    starts: Sequence[np.ndarray],
    max_iters: int = 12,
    rel_step: float = 0.02,
    budget_per_start: int = 40,
    bound_tol: float = 0.02,
    enough_chi2n: float | None = None,
) -> FitOutput:
    """Fit from every start with sysid.optimize (mujoco backend), keep the lowest cost.

    ``enough_chi2n``: once a start ends with cost / residuals at or below it (a whitened
    residual at the noise), the later starts are skipped: none can do measurably better.

    The CI comes from sysid.calculate_intervals on a fresh Jacobian at the optimum, with the
    residual variance estimated from the fit (so it stays honest if σ was misjudged).
    """
    if not free:
        r = residual(np.zeros(0))
        return FitOutput(np.zeros(0), float(r @ r), np.zeros(0), [], r.size, 0)
    lo = np.array([p.lo for p in free])
    hi = np.array([p.hi for p in free])
    scale = np.array([p.scale for p in free])
    best_x, best_cost, best_jac, best_x0 = None, math.inf, None, None
    margin = 0.02 * (hi - lo)  # starts are kept this far inside the box (sysid's advice)
    tried, n_res = 0, 0
    for x0 in starts:
        if tried and enough_chi2n is not None and best_cost <= enough_chi2n * n_res:
            break
        tried += 1
        x0 = np.clip(np.asarray(x0, dtype=float), lo + margin, hi - margin)
        tracked = _Tracked(free, residual, budget_per_start)
        jac = None
        try:
            # a coarse regulariser ladder: fine 10^0.1 steps each cost a rollout, and a simulated
            # friction makes the cost surface rough at small scales
            opt, res = sysid.optimize(
                _pdict(free, x0), tracked, optimizer="mujoco", verbose=False,
                max_iters=max_iters, eps=rel_step, xtol=1e-3, mu_min=1e-3, mu_factor=10.0,
                mu_max=1e3, output=io.StringIO(),
            )  # fmt: skip
            x = opt.as_vector() * scale
            jac = np.asarray(res.jac)  # at the end point, normalised units
        except _OutOfBudgetError:
            x = tracked.best_x if tracked.best_x is not None else x0
        r = residual(x)
        cost, n_res = float(r @ r), r.size
        if tracked.best_x is not None and tracked.best_cost < cost:
            x, cost, jac = tracked.best_x, tracked.best_cost, None
        if cost < best_cost:
            best_x, best_cost, best_jac, best_x0 = x, cost, jac, x0
    assert best_x is not None and best_x0 is not None
    r0 = residual(best_x)
    if best_jac is None or best_jac.shape != (r0.size, len(free)):
        best_jac = _jacobian(free, residual, best_x, r0, rel_step) * scale
    J = best_jac / scale
    _cov, ci = sysid.calculate_intervals([r0], J)
    # within a small part of the parameter's own scale (not of its range: a damping allowed up
    # to 50 N m s/rad and fitted at 0.3 is not at the bound 0)
    at_bound = [
        p.label
        for p, v in zip(free, best_x, strict=True)
        if v - p.lo <= bound_tol * p.scale or p.hi - v <= bound_tol * p.scale
    ]
    # a parameter that ends where its start was put, next to a bound, was never moved from it
    # (k2_scale of a stiffness law ended at exactly 0.10, 2 % inside its bound 0): the data
    # pushes it against the bound as much as one sitting on it
    for p, v, v0, m in zip(free, best_x, best_x0, margin, strict=True):
        stuck = abs(v - v0) <= bound_tol * p.scale
        near = min(v - p.lo, p.hi - v) <= m + bound_tol * p.scale
        if stuck and near and p.label not in at_bound:
            at_bound.append(f"{p.label} (never moved from its start next to a bound)")
    return FitOutput(best_x, best_cost, np.asarray(ci), at_bound, r0.size, tried)
