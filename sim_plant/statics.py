"""Length commands that hold a posture, from the twin's true (wrapped) routes and gravity statics.

This is the model-based way to drive a twin without RMAE: find tensions f >= f_bias that balance
gravity through the wrapped-route muscle Jacobian (G^T f / 1000 = gravity torque, least tension
above f_bias plus a co-contraction floor), add each elastic element's stretch, and
subtract the stiffness loop's compensation l_comp(f) = -(f - f_bias)/K so the motor driver sends
exactly f at rest.

The co-contraction floor (``cocontraction_n`` above f_bias, 10 N by default) keeps every wire
off the kink of max(0, K (l - l_ref)), where a muscle resists only being stretched and a posture
held at least tension is only neutrally stable. On arm5 (12 random targets, ramped commands)
0 N and 10 N reached all within 1 degree, 20 N drifted 11 degrees once (S-y: much tension over
the rotator wraps destabilises it), so the floor stays small.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from robot.geometry import GeometricModel
from schemas.robot import RobotSpec
from sim_plant.model import RouteProbe

_REG = 1e-3  # weight on extra tension [1/N]: picks the least co-contraction among exact solutions


def holding_tensions_n(G_mm: np.ndarray, gravity_nm: np.ndarray, f_min_n: float) -> np.ndarray:
    """(M, D) Jacobian [mm/rad], (D,) gravity torque [N m] -> (M,) tensions >= f_min [N]."""
    M = G_mm.shape[0]
    A = G_mm.T / 1000.0
    rhs = gravity_nm - A @ np.full(M, f_min_n)
    extra, _ = nnls(np.vstack([A, _REG * np.eye(M)]), np.concatenate([rhs, np.zeros(M)]))
    return np.asarray(f_min_n + extra)


class StaticsCommander:
    """l_ref [mm] (and the tensions it implies) that hold a posture on the nominal twin."""

    def __init__(
        self, spec: RobotSpec, probe: RouteProbe | None = None, cocontraction_n: float = 10.0
    ) -> None:
        self.spec = spec
        self.cocontraction_n = cocontraction_n
        self.probe = probe if probe is not None else RouteProbe(spec)
        self.geo = GeometricModel(spec)
        self._origin_mm = np.array([m.length_origin_mm for m in spec.muscles])

    def tensions_n(self, theta_rad: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta_rad, dtype=float).reshape(1, -1)
        G = self.probe.moment_jacobian(theta)[0]
        tau_g = self.geo.gravity_torque_nm(theta)[0]
        return holding_tensions_n(G, tau_g, self.spec.control.f_bias_n + self.cocontraction_n)

    def command_mm(self, theta_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(D,) posture -> (l_ref (M,) [mm], f (M,) [N]) for the wrapped route with stretch."""
        theta = np.asarray(theta_rad, dtype=float).reshape(1, -1)
        f = self.tensions_n(theta[0])
        l_cur = self.probe.route_lengths_mm(theta)[0] - self.geo.stretch_mm(f) - self._origin_mm
        c = self.spec.control
        return l_cur - (f - c.f_bias_n) / c.k_stiff_n_per_mm, f
