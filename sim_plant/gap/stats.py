"""Gap statistics on plain arrays: noise σ at rest, χ²/N, RMSE, BIC and where a residual lives.

Every array is (frames, channels). Residuals are whitened by the per-channel noise σ estimated from
the measured data while the robot rests, so χ²/N ≈ 1 is the noise floor.
"""

from __future__ import annotations

import math

import numpy as np

_MAD_TO_SIGMA = 1.4826
# relative standard error of ``sigma_at_rest``'s σ from n rest pairs of white noise, times √n:
# 1.166 for the MAD of n independent samples (its efficiency 0.368), more here because
# neighbouring first differences share a frame (taken from a Monte Carlo of sigma_at_rest, which
# tests/gap/test_stats.py repeats)
_MAD_REL_SE = 1.27


class GapDataError(ValueError):
    """Measured data that the gap workflow cannot use (too short, no rest, bad shapes)."""


def rest_mask(
    command: np.ndarray, min_frames: int = 20, settle_frames: int = 30, tol: float = 1e-9
) -> np.ndarray:
    """Frames where the command has been constant for ``settle_frames`` and stays constant.

    Only runs of at least ``min_frames`` such frames count: short pauses are not rest.
    """
    command = np.asarray(command, dtype=float)
    if command.ndim != 2 or command.shape[0] < 2:
        raise GapDataError(f"command must be (frames, muscles), got shape {command.shape}")
    still = np.r_[False, np.all(np.abs(np.diff(command, axis=0)) <= tol, axis=1)]
    mask = np.zeros(len(still), dtype=bool)
    start = None
    for i, s in enumerate(np.r_[still, False]):
        if s and start is None:
            start = i
        elif not s and start is not None:
            first = start + settle_frames
            if i - first >= min_frames:
                mask[first:i] = True
            start = None
    return mask


def sigma_at_rest(values: np.ndarray, mask: np.ndarray, floor: float = 1e-9) -> np.ndarray:
    """Per-channel noise σ from first differences inside rest runs (robust to slow settling).

    At rest the true signal is constant, so a frame-to-frame difference is the difference of two
    independent noise samples: σ = MAD(Δy) · 1.4826 / √2.
    """
    values = np.asarray(values, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    if values.shape[0] != mask.shape[0]:
        raise GapDataError(f"mask has {mask.shape[0]} frames, values {values.shape[0]}")
    pair = mask[1:] & mask[:-1]
    if pair.sum() < 10:
        raise GapDataError(f"only {int(pair.sum())} frame pairs at rest: cannot estimate noise σ")
    diffs = np.diff(values, axis=0)[pair]
    med = np.median(diffs, axis=0)
    sigma = _MAD_TO_SIGMA * np.median(np.abs(diffs - med), axis=0) / math.sqrt(2.0)
    return np.asarray(np.maximum(sigma, floor), dtype=float)


def rest_pairs(mask: np.ndarray) -> int:
    """How many frame pairs at rest ``sigma_at_rest`` estimates σ from."""
    mask = np.asarray(mask, dtype=bool)
    return int((mask[1:] & mask[:-1]).sum())


def noise_floor(n_pairs: int, n_channels: int, z: float = 3.0) -> float:
    """The held-out χ²/N that noise alone stays below, with σ from ``n_pairs`` rest pairs.

    χ²/N of a channel scales as σ̂⁻², so a σ̂ off by its relative error e moves it by 2e; the
    mean over ``n_channels`` channels, whose σ are estimated independently, by 2e/√C. The floor
    is ``z`` such errors above 1: a recording with many rest frames or many channels knows its
    noise better and allows less.
    """
    if n_pairs < 1 or n_channels < 1:
        raise GapDataError(
            f"a noise floor needs rest pairs and channels, got {n_pairs} and {n_channels}"
        )
    return 1.0 + z * 2.0 * _MAD_REL_SE / math.sqrt(n_pairs * n_channels)


def chi2n(residual: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """χ²/N per channel of a residual whitened by ``sigma``."""
    z = np.asarray(residual, dtype=float) / np.asarray(sigma, dtype=float)
    return np.asarray(np.mean(z * z, axis=0), dtype=float)


def rmse(residual: np.ndarray) -> np.ndarray:
    """Root-mean-square residual per channel, in the channel's physical unit."""
    r = np.asarray(residual, dtype=float)
    return np.asarray(np.sqrt(np.mean(r * r, axis=0)), dtype=float)


def pooled_chi2n(residual: np.ndarray, sigma: np.ndarray) -> float:
    """One number for the whole gap: χ²/N averaged over channels (each channel weighs the same)."""
    return float(np.mean(chi2n(residual, sigma)))


def bic(chi2_total: float, n_params: int, n_points: int) -> float:
    """Bayesian information criterion for Gaussian residuals of known σ: χ² + k ln N."""
    if n_points <= 0:
        raise GapDataError("BIC needs at least one residual")
    return float(chi2_total + n_params * math.log(n_points))


def _binned(z2: np.ndarray, labels: np.ndarray, names: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for k, name in enumerate(names):
        sel = labels == k
        if sel.sum() >= 5:
            out[name] = float(np.mean(z2[sel]))
    return out


def localise(
    residual: np.ndarray,
    sigma: np.ndarray,
    channels: list[str],
    theta_rad: np.ndarray,
    tension_n: np.ndarray,
    top: int = 3,
    vel_tol_rad_per_frame: float = 1e-4,
) -> dict[str, object]:
    """Where the gap lives: worst channels, and for each χ²/N by posture, velocity sign and load.

    Posture bins are the terciles of the first joint's angle (of the joint that moves most);
    velocity sign comes from that joint's frame-to-frame change; load is the tercile of the
    mean tension.
    """
    z = np.asarray(residual, dtype=float) / np.asarray(sigma, dtype=float)
    z2 = z * z
    per = np.mean(z2, axis=0)
    order = np.argsort(per)[::-1][:top]
    theta = np.asarray(theta_rad, dtype=float)
    j = int(np.argmax(np.std(theta, axis=0)))
    q = theta[:, j]
    q_edges = np.quantile(q, [1 / 3, 2 / 3])
    q_lab = np.searchsorted(q_edges, q)
    dq = np.gradient(q)
    v_lab = np.where(dq > vel_tol_rad_per_frame, 0, np.where(dq < -vel_tol_rad_per_frame, 1, 2))
    load = np.mean(np.asarray(tension_n, dtype=float), axis=1)
    l_lab = np.searchsorted(np.quantile(load, [1 / 3, 2 / 3]), np.atleast_1d(load))
    lo, mid, hi = (float(np.degrees(x)) for x in (q.min(), q_edges[0], q_edges[1]))
    q_names = [f"{lo:.0f}..{mid:.0f}deg", f"{mid:.0f}..{hi:.0f}deg", f">{hi:.0f}deg"]
    worst = []
    for c in order:
        worst.append(
            {
                "channel": channels[c],
                "chi2n": float(per[c]),
                "by_posture": _binned(z2[:, c], q_lab, q_names),
                "by_velocity_sign": _binned(z2[:, c], v_lab, ["positive", "negative", "still"]),
                "by_load": _binned(z2[:, c], l_lab, ["low", "mid", "high"]),
                "mean_residual": float(np.mean(residual[:, c])),
            }
        )
    return {"posture_joint": j, "worst_channels": worst}
