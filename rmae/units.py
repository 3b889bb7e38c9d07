"""The one place where physical units (rad, N, mm) meet the network's units (rad, N/200, mm/100).

The paper scales every input to roughly unit size: θ stays in rad, f is divided by 200 N and l by
100 mm. The controller's torque term ‖τ_ref + Gᵀf‖ is evaluated in the sensors' own units, G in
mm/rad and f in N, so Gᵀf and τ_ref are in N·mm (``TORQUE_LOSS_PER_NM`` = 1000). With the paper's
w3 = 0.01 that makes 1 N·m of imbalance cost 10, against ~0.3 for the whole tension term: the
torque balance acts as the near-hard constraint of the QP the paper compares with (minimise ‖f‖
subject to τ_ref = −Gᵀf). Evaluated in network units instead (τ/20), the term would weigh ~1/500
of that and the controller would ignore gravity.
"""

from __future__ import annotations

import numpy as np

THETA_NET_PER_RAD = 1.0
F_NET_PER_N = 1.0 / 200.0
L_NET_PER_MM = 1.0 / 100.0
# G_net = dl_net/dθ = (1/100 per mm)·(1000 mm/m)·G_phys[m/rad] = 10·G_phys; f_net = f/200.
# Gᵀ_net f_net = (10/200)·Gᵀ_phys f  ->  τ_net = τ[N·m]/20.
TORQUE_NET_PER_NM = 1000.0 * L_NET_PER_MM * F_NET_PER_N
# the torque term of L_control: τ in N·mm, and Gᵀf from network-unit G and f scaled to N·mm
TORQUE_LOSS_PER_NM = 1000.0
GTF_LOSS_PER_NET = 1.0 / (L_NET_PER_MM * F_NET_PER_N)

_F32 = np.float32


def theta_to_net(theta_rad: np.ndarray) -> np.ndarray:
    return np.asarray(theta_rad, dtype=_F32) * _F32(THETA_NET_PER_RAD)


def theta_from_net(theta_net: np.ndarray) -> np.ndarray:
    return np.asarray(theta_net, dtype=np.float64) / THETA_NET_PER_RAD


def f_to_net(f_n: np.ndarray) -> np.ndarray:
    return np.asarray(f_n, dtype=_F32) * _F32(F_NET_PER_N)


def f_from_net(f_net: np.ndarray) -> np.ndarray:
    return np.asarray(f_net, dtype=np.float64) / F_NET_PER_N


def l_to_net(l_mm: np.ndarray) -> np.ndarray:
    return np.asarray(l_mm, dtype=_F32) * _F32(L_NET_PER_MM)


def l_from_net(l_net: np.ndarray) -> np.ndarray:
    return np.asarray(l_net, dtype=np.float64) / L_NET_PER_MM


def torque_to_net(tau_nm: np.ndarray) -> np.ndarray:
    return np.asarray(tau_nm, dtype=_F32) * _F32(TORQUE_NET_PER_NM)


def state_to_net(
    theta_rad: np.ndarray, f_n: np.ndarray, l_mm: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return theta_to_net(theta_rad), f_to_net(f_n), l_to_net(l_mm)


def state_from_net(
    theta_net: np.ndarray, f_net: np.ndarray, l_net: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return theta_from_net(theta_net), f_from_net(f_net), l_from_net(l_net)
