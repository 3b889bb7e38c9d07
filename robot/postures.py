"""The rest posture and the one random-posture sampler of a robot.

``rest_posture`` is where a robot waits with no target: its description's ``nominal_theta_rad``,
else the middle of every joint range (always inside the ranges, unlike zeros).

``sample_postures`` draws joint angles uniformly inside the ranges, ``margin_frac`` of each range
away from both limits (the paper's "random joint angles within the joint angle range"); every
experiment, the harness, the twin's recordings and the benchmarks use it, so their targets come
from the same distribution. ``accept`` filters postures (the twin keeps only holdable ones).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from schemas.robot import RobotSpec

POSTURE_MARGIN_FRAC = 0.10


def joint_bounds(spec: RobotSpec) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) [rad] of every joint."""
    lo, hi = np.array(spec.joint_ranges_rad(), dtype=float).T
    return lo, hi


def rest_posture(spec: RobotSpec) -> np.ndarray:
    """θ [rad] the robot holds without a target."""
    if spec.nominal_theta_rad is not None:
        return np.asarray(spec.nominal_theta_rad, dtype=float)
    lo, hi = joint_bounds(spec)
    return np.asarray(0.5 * (lo + hi), dtype=float)


def posture_range(
    spec: RobotSpec, margin_frac: float = POSTURE_MARGIN_FRAC
) -> tuple[np.ndarray, np.ndarray]:
    """The sampled range: the joint ranges less ``margin_frac`` of each at both ends."""
    if not 0.0 <= margin_frac < 0.5:
        raise ValueError(f"margin_frac must be in [0, 0.5), got {margin_frac}")
    lo, hi = joint_bounds(spec)
    pad = margin_frac * (hi - lo)
    return lo + pad, hi - pad


def sample_postures(
    spec: RobotSpec,
    n: int,
    rng: np.random.Generator,
    margin_frac: float = POSTURE_MARGIN_FRAC,
    accept: Callable[[np.ndarray], bool] | None = None,
    max_tries_per_posture: int = 50,
) -> np.ndarray:
    """(n, D) postures, uniform in ``posture_range``; with ``accept``, only those it accepts
    (drawn one at a time, at most ``max_tries_per_posture`` · n draws, else ValueError)."""
    lo, hi = posture_range(spec, margin_frac)
    if accept is None:
        return rng.uniform(lo, hi, size=(n, spec.D))
    out: list[np.ndarray] = []
    for _ in range(max_tries_per_posture * n):
        theta = rng.uniform(lo, hi)
        if accept(theta):
            out.append(theta)
            if len(out) == n:
                return np.array(out)
    raise ValueError(f"{spec.name}: found only {len(out)} acceptable postures of {n}")
