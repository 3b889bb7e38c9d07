"""A small analytic 1-DOF, 3-muscle plant standing in for the geometric model in unit tests.

l_i(θ, f) = a_i + b_i·sin(θ + φ_i) − stretch(f_i), stretch = f/k1 − tiny quadratic softening [mm].
"""

from __future__ import annotations

import numpy as np

D, M = 1, 3
THETA_RANGE = (-0.5, 1.5)
F_RANGE = (5.0, 150.0)
_A = np.array([20.0, -10.0, 5.0])
_B = np.array([-35.0, 40.0, -25.0])
_PHI = np.array([0.2, -0.3, 0.5])
K1 = 4.0  # N/mm


def lengths_mm(theta_rad: np.ndarray, f_n: np.ndarray) -> np.ndarray:
    stretch = f_n / K1 - 0.002 * (f_n / K1) ** 2
    return _A + _B * np.sin(theta_rad + _PHI) - stretch


def tensions_n(theta_rad: np.ndarray, l_mm: np.ndarray) -> np.ndarray:
    """Inverse of lengths_mm in f (the quadratic solved for the stretch)."""
    s = _A + _B * np.sin(theta_rad + _PHI) - l_mm
    x = (1.0 - np.sqrt(1.0 - 4.0 * 0.002 * s)) / (2.0 * 0.002)
    return x * K1


def jacobian_mm_per_rad(theta_rad: np.ndarray) -> np.ndarray:
    return (_B * np.cos(theta_rad + _PHI))[..., None]


def sample(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    theta = rng.uniform(*THETA_RANGE, size=(n, D))
    f = rng.uniform(*F_RANGE, size=(n, M))
    return theta, f, lengths_mm(theta, f)
