"""Screening: a one-step linearised fit of every candidate at the current model, cheap enough to
run on the whole library before any multi-start fit.

A candidate's training residual is linearised in its parameters around their "no effect" value,
r(p) ≈ r0 + J (p - p_nominal), and the bounded least-squares step gives the training χ² it could
at best reach that way and a parameter estimate (the first start of its fit, if it is fitted).

Where the columns of J come from:
- effects that change only what the sensors read (loadcell bias and gain, a pure sensor delay)
  have exact or first-order columns in the current model's own prediction: no replay at all;
- every other effect costs one replay per parameter (a secant to its probe value) on a subset of
  the training trajectories (``EngineConfig.screen_trajectories``): the ranking needs the
  effect's shape in the residual, not all the data's precision.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from sim_plant.gap import library as lib
from sim_plant.gap.select import Candidate

# effects that leave the plant alone and transform its reading (sim_plant/effects/sensor.py):
# screened from the current prediction
SENSOR_ONLY = frozenset({"loadcell_bias", "loadcell_gain", "sensor_delay", "joint_encoder_offset"})


@dataclass
class Base:
    """The current model on the screening trajectories: whitened residual, prediction and its
    rate of change (both (N, C), scored frames stacked)."""

    r0: np.ndarray  # (N * C,)
    pred: np.ndarray  # (N, C) physical units
    rate: np.ndarray  # (N, C) per second
    sigma: np.ndarray  # (C,)
    D: int
    M: int


def sensor_columns(base: Base, cand: Candidate, muscle_index: int | None) -> np.ndarray:
    """Whitened d r / d p of a sensor-only candidate, (N * C, n_params), from the prediction.

    loadcell bias b: f_i + b, so d f_i / d b = 1; loadcell gain g: g f_i, so d f_i / d g = f_i;
    delay tau [ms]: y(t - tau) ≈ y(t) - tau y'(t), so d y / d tau = -y' / 1000 on every channel;
    joint-angle encoder offset [deg]: d theta_j / d offset = pi / 180 on that joint's channel.
    """
    col = np.zeros_like(base.pred)
    if cand.effect == "sensor_delay":
        col = -base.rate * 1e-3
    elif cand.effect == "joint_encoder_offset":  # theta_j + offset [deg]: d theta_j = pi/180
        joints = [cand.at - 1] if cand.selector == "joint" and cand.at else list(range(base.D))
        col[:, joints] = np.pi / 180.0
    elif muscle_index is None:
        raise ValueError(f"{cand.key}: a loadcell candidate needs a muscle")
    else:
        f = base.D + muscle_index
        col[:, f] = 1.0 if cand.effect == "loadcell_bias" else base.pred[:, f]
    return np.asarray(col / base.sigma, dtype=float).reshape(-1, 1)


def linear_step(cand: Candidate, r0: np.ndarray, J: np.ndarray) -> tuple[float, dict[str, float]]:
    """Bounded least squares of r0 + J s over the candidate's box: (χ², parameter values)."""
    free = lib.free_params(cand)
    nominal = lib.nominal(cand)
    lo = np.array([p.lo - nominal[p.name] for p in free])
    hi = np.array([p.hi - nominal[p.name] for p in free])
    ok = np.all(np.isfinite(J), axis=0)
    step = np.zeros(len(free))
    if ok.any():
        step[ok] = lsq_linear(J[:, ok], -r0, bounds=(lo[ok], hi[ok])).x
    r = r0 + J[:, ok] @ step[ok]
    values = {p.name: float(nominal[p.name] + s) for p, s in zip(free, step, strict=True)}
    return float(r @ r), values


def credible(cand: Candidate, estimate: dict[str, float]) -> dict[str, float]:
    """The estimate with every component that ran into its box edge put back to nominal: a
    linearised step there is no credible value (a point moved along the hinge axis has a
    second-order column only)."""
    out = dict(estimate)
    for p in lib.free_params(cand):
        edge = 0.02 * (p.hi - p.lo)
        if min(out[p.name] - p.lo, p.hi - out[p.name]) <= edge:
            out[p.name] = p.nominal
    return out


def extrapolates(cand: Candidate, estimate: dict[str, float], factor: float = 1.5) -> bool:
    """True when the linear step moves some parameter more than ``factor`` times as far from
    nominal as the probe the secant was taken at: the linearisation is then a guess."""
    nominal, probe = lib.nominal(cand), lib.probe(cand)
    return any(
        abs(estimate[p.name] - nominal[p.name]) > factor * abs(probe[p.name] - nominal[p.name])
        for p in lib.free_params(cand)
    )


def secant_columns(
    cand: Candidate,
    r0: np.ndarray,
    residual: Callable[[dict[str, float]], np.ndarray],
    refine_ratio: float = 2.0,
) -> np.ndarray:
    """One replay per parameter: (r(probe) - r0) / (probe - nominal), other parameters nominal.

    Where the probe makes the fit more than ``refine_ratio`` times worse than the current model,
    the response is far from linear over that step (all of arm5's wraps 20 % larger throw the
    fit 40 times worse, 15 % larger is the hidden truth): one more replay at half the step, and
    the column whose own step predicts the lower χ² is kept.
    """
    nominal, probe = lib.nominal(cand), lib.probe(cand)
    base = float(r0 @ r0)
    cols = []
    for p in lib.free_params(cand):
        d = probe[p.name] - nominal[p.name]
        r1 = residual({**nominal, p.name: probe[p.name]})
        col = (r1 - r0) / d
        if float(r1 @ r1) > refine_ratio * base:
            half = (residual({**nominal, p.name: nominal[p.name] + d / 2}) - r0) / (d / 2)
            col = min((col, half), key=lambda c: _one_d_chi2(r0, c))
        cols.append(col)
    return np.stack(cols, axis=1)


def _one_d_chi2(r0: np.ndarray, col: np.ndarray) -> float:
    """χ² left after the unbounded 1-D least-squares step along ``col``."""
    cc = float(col @ col)
    return float(r0 @ r0) - (float(col @ r0) ** 2 / cc if cc > 0 else 0.0)
