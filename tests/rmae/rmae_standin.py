"""A small analytic 1-DOF, 3-muscle plant standing in for the geometric model in unit tests.

l_i(θ, f) = a_i + b_i·(θ + 0.15·sin(2θ + φ_i)) − stretch(f_i), stretch = f/k1 − a small quadratic
softening [mm]. Each route length is monotone in θ (moment arms vary ±30 % but keep their sign),
as for a real elbow.
"""

from __future__ import annotations

import numpy as np

D, M = 1, 3
THETA_RANGE = (-0.5, 1.5)
F_RANGE = (0.0, 150.0)
_A = np.array([20.0, -10.0, 5.0])
_B = np.array([-35.0, 40.0, -25.0])
_PHI = np.array([0.2, -0.3, 0.5])
K1 = 4.0  # N/mm


def _route(theta_rad: np.ndarray) -> np.ndarray:
    return theta_rad + 0.15 * np.sin(2.0 * theta_rad + _PHI)


def lengths_mm(theta_rad: np.ndarray, f_n: np.ndarray) -> np.ndarray:
    stretch = f_n / K1 - 0.002 * (f_n / K1) ** 2
    return _A + _B * _route(theta_rad) - stretch


def tensions_n(theta_rad: np.ndarray, l_mm: np.ndarray) -> np.ndarray:
    """Inverse of lengths_mm in f (the quadratic solved for the stretch)."""
    s = _A + _B * _route(theta_rad) - l_mm
    x = (1.0 - np.sqrt(1.0 - 4.0 * 0.002 * s)) / (2.0 * 0.002)
    return x * K1


def jacobian_mm_per_rad(theta_rad: np.ndarray) -> np.ndarray:
    return (_B * (1.0 + 0.3 * np.cos(2.0 * theta_rad + _PHI)))[..., None]


def sample(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    theta = rng.uniform(*THETA_RANGE, size=(n, D))
    f = rng.uniform(*F_RANGE, size=(n, M))
    return theta, f, lengths_mm(theta, f)
