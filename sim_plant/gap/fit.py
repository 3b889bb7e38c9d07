"""Multi-start bounded least squares through mujoco.sysid, with confidence intervals.

The residual is any function of physical parameter values; here the optimiser works on values
divided by a per-parameter scale so that one finite-difference step fits every parameter (a step
of 1e-8 N on a friction simulated by a constraint solver measures nothing but round-off).
"""

from __future__ import annotations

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


def _vectorised(free: Sequence[FreeParam], residual: Residual) -> Callable[..., tuple]:
    scale = np.array([p.scale for p in free])

    def fn(x: np.ndarray, _params: sysid.ParameterDict) -> tuple[list[np.ndarray], None, None]:
        if x.ndim == 1:
            return [residual(x * scale)], None, None
        cols = [residual(x[:, i] * scale) for i in range(x.shape[1])]
        return [np.stack(cols, axis=1)], None, None

    return fn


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
    bound_tol: float = 0.01,
) -> FitOutput:
    """Fit from every start with sysid.optimize (mujoco backend), keep the lowest cost.

    The CI comes from sysid.calculate_intervals on a fresh Jacobian at the optimum, with the
    residual variance estimated from the fit (so it stays honest if σ was misjudged).
    """
    if not free:
        r = residual(np.zeros(0))
        return FitOutput(np.zeros(0), float(r @ r), np.zeros(0), [], r.size, 0)
    fn = _vectorised(free, residual)
    lo = np.array([p.lo for p in free])
    hi = np.array([p.hi for p in free])
    best_x, best_cost = None, math.inf
    for x0 in starts:
        x0 = np.clip(np.asarray(x0, dtype=float), lo + 0.02 * (hi - lo), hi - 0.02 * (hi - lo))
        pd = _pdict(free, x0)
        opt, _res = sysid.optimize(
            pd,
            fn,
            optimizer="mujoco",
            verbose=False,
            max_iters=max_iters,
            eps=rel_step,
            xtol=1e-4,
        )
        x = opt.as_vector() * np.array([p.scale for p in free])
        r = residual(x)
        cost = float(r @ r)
        if cost < best_cost:
            best_x, best_cost = x, cost
    assert best_x is not None
    r0 = residual(best_x)
    J = _jacobian(free, residual, best_x, r0, rel_step)
    _cov, ci = sysid.calculate_intervals([r0], J)
    span = hi - lo
    at_bound = [
        p.label
        for p, v, s in zip(free, best_x, span, strict=True)
        if v - p.lo <= bound_tol * s or p.hi - v <= bound_tol * s
    ]
    return FitOutput(best_x, best_cost, np.asarray(ci), at_bound, r0.size, len(starts))
