"""What is left of the gap after the best correction, and where: channel, muscle or joint, posture
range and frequency band, on held-out trajectories.

When the library cannot close the gap this is the report's answer ("unexplained" and where);
when it can, it shows that what is left is noise. It also gives the factor by which the
confidence intervals of a model that does not fit are widened: a misfit leaves a residual that is
correlated in time, so the frames carry fewer independent samples than they number (the integrated
autocorrelation time τ of the whitened residual), and the interval grows by √τ.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from schemas.robot import RobotSpec

# frequency bands of the residual [Hz]: static offsets and slow drifts, the moves themselves
# (0.35-1.8 s minimum-jerk profiles), their fast edges, and what is faster than any command
BANDS: tuple[tuple[str, float, float], ...] = (
    ("below 0.5 Hz (static or slow)", 0.0, 0.5),
    ("0.5-2 Hz (the moves)", 0.5, 2.0),
    ("2-10 Hz (fast edges)", 2.0, 10.0),
    ("above 10 Hz", 10.0, np.inf),
)


def _channel_part(spec: RobotSpec, channel: str) -> dict[str, Any]:
    """The muscle or joint a channel belongs to (``f_3`` -> muscle 3, ``theta_elbow`` -> joint)."""
    if channel.startswith("theta_"):
        name = channel[len("theta_") :]
        return {"joint": spec.joint_names.index(name) + 1, "joint_name": name}
    return {"muscle": int(channel.split("_", 1)[1])}


def band_excess(z: list[np.ndarray], period_s: float) -> dict[str, float]:
    """Share of the residual's power above white noise in each band, for one whitened channel
    given per trajectory. White noise of unit variance has a flat periodogram of mean 1, which
    is taken off before the shares are formed."""
    excess = np.zeros(len(BANDS))
    for seg in z:
        n = len(seg)
        if n < 8:
            continue
        spec = np.abs(np.fft.rfft(seg)) ** 2 / n
        freq = np.fft.rfftfreq(n, period_s)
        extra = np.maximum(spec - 1.0, 0.0)
        for b, (_, lo, hi) in enumerate(BANDS):
            excess[b] += float(extra[(freq >= lo) & (freq < hi)].sum())
    total = excess.sum()
    shares = excess / total if total > 0 else excess
    return {name: float(s) for (name, _, _), s in zip(BANDS, shares, strict=True)}


def autocorrelation_time(z: list[np.ndarray], max_lag: int = 300) -> float:
    """Integrated autocorrelation time of a whitened residual (1 for white noise), summed until
    the autocorrelation first falls below 0.05."""
    num = np.zeros(max_lag + 1)
    for seg in z:
        seg = seg - seg.mean()
        n = len(seg)
        for k in range(min(max_lag, n - 1) + 1):
            num[k] += float(seg[: n - k] @ seg[k:])
    if num[0] <= 0:
        return 1.0
    rho = num / num[0]
    tau = 1.0
    for k in range(1, max_lag + 1):
        if rho[k] < 0.05:
            break
        tau += 2.0 * rho[k]
    return float(tau)


def equation_error(spec: RobotSpec, measured: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """χ²/N per muscle of the constitutive equation error on measured frames (N, D + 2M):
    l - (route(theta) - length origin - stretch(f)), with the nominal wrapped route. It needs no
    replay and no correction: a muscle whose own geometry, encoder or elastic element is off
    shows here, while a posture error that moves every muscle's length and tension through the
    stiffness loop does not. Whitened by the channel noise carried through the equation."""
    from robot.geometry import GeometricModel
    from sim_plant.model import RouteProbe

    D, M = spec.D, spec.M
    sub = measured[:: max(1, len(measured) // 600)]
    theta, f, l = sub[:, :D], sub[:, D : D + M], sub[:, D + M :]
    origin = np.array([m.length_origin_mm for m in spec.muscles])
    geo = GeometricModel(spec)
    e = l - (RouteProbe(spec).route_lengths_mm(theta) - origin - geo.stretch_mm(f))
    G = RouteProbe(spec).moment_jacobian(theta[:: max(1, len(theta) // 20)])  # (n, M, D)
    g_th = np.sqrt(np.mean(np.sum((G * sigma[:D]) ** 2, axis=2), axis=0))  # (M,)
    df = np.maximum(f, spec.control.f_bias_n)
    soft = np.mean(geo.stretch_mm(df + 1.0) - geo.stretch_mm(df), axis=0)  # mm per N
    s_e = np.sqrt(sigma[D + M :] ** 2 + g_th**2 + (soft * sigma[D : D + M]) ** 2)
    return np.asarray(np.mean((e / s_e) ** 2, axis=0), dtype=float)


def _posture_joint(spec: RobotSpec, part: dict[str, Any], theta: np.ndarray) -> int:
    """0-based joint whose angle the posture bins use: the channel's own joint, or the joint the
    muscle's route length depends on most over the recorded postures, else the most moving."""
    if "joint" in part:
        return int(part["joint"]) - 1
    if "muscle" in part and spec.D > 1:
        from sim_plant.model import RouteProbe

        i = spec.muscle_index(int(part["muscle"]))
        G = RouteProbe(spec).moment_jacobian(theta[:: max(1, len(theta) // 40)])[:, i, :]
        return int(np.argmax(np.mean(np.abs(G), axis=0) * np.std(theta, axis=0)))
    return int(np.argmax(np.std(theta, axis=0)))


def _posture_bins(z2: np.ndarray, q: np.ndarray, bins: int = 4) -> list[dict[str, Any]]:
    edges = np.quantile(q, np.linspace(0, 1, bins + 1))
    lab = np.clip(np.searchsorted(edges, q, side="right") - 1, 0, bins - 1)
    out = []
    for b in range(bins):
        sel = lab == b
        if sel.sum() >= 5:
            out.append({"from_deg": float(np.degrees(edges[b])),
                        "to_deg": float(np.degrees(edges[b + 1])),
                        "chi2n": float(np.mean(z2[sel]))})  # fmt: skip
    return out


def remaining(
    spec: RobotSpec,
    residual: list[np.ndarray],
    sigma: np.ndarray,
    channels: list[str],
    theta: list[np.ndarray],
    period_s: float,
    held_chi2n: float,
    floor_chi2n: float,
    measured: np.ndarray | None = None,
) -> dict[str, Any]:
    """Where the held-out gap after the correction lives. ``residual`` and ``theta`` are per
    held-out trajectory (scored frames; residual in physical units, (N_k, C)); ``measured``
    (those frames' measured values, stacked) places the gap on a muscle by the equation error
    (``equation_error``) rather than by the muscle's worst channel."""
    z = [np.asarray(r, dtype=float) / sigma for r in residual]
    zz = np.vstack(z)
    per = np.mean(zz * zz, axis=0)
    D, M = spec.D, spec.M
    c = int(np.argmax(per))
    part = _channel_part(spec, channels[c])
    # the muscle and the joint with the worst channels, each named whatever the worst one is
    m_scores = np.maximum(per[D : D + M], per[D + M :])
    eq = None if measured is None else equation_error(spec, measured, sigma)
    muscle = spec.muscle_numbers[int(np.argmax(m_scores if eq is None else eq))]
    joint = int(np.argmax(per[:D])) + 1
    q_all = np.vstack(theta)
    j = _posture_joint(spec, part, q_all)
    bins = _posture_bins(zz[:, c] ** 2, q_all[:, j])
    worst_bin = max(bins, key=lambda b: b["chi2n"]) if bins else None
    bands = band_excess([zk[:, c] for zk in z], period_s)
    band = max(bands, key=lambda k: bands[k])
    tau = float(np.average([autocorrelation_time([zk[:, k] for zk in z]) for k in range(len(per))],
                           weights=per))  # fmt: skip
    where = f"muscle #{part['muscle']}" if "muscle" in part else f"joint {part['joint_name']}"
    at = ""
    if worst_bin is not None:
        at = (f", worst at {spec.joint_names[j]} {worst_bin['from_deg']:.0f}.."
              f"{worst_bin['to_deg']:.0f} deg (chi2/N {worst_bin['chi2n']:.3g})")  # fmt: skip
    above = held_chi2n > floor_chi2n
    line = (
        f"Remaining gap: held-out chi2/N {held_chi2n:.3g} "
        f"({'above' if above else 'within'} the noise floor {floor_chi2n:g}), "
        f"mostly in {channels[c]} ({where}, chi2/N {per[c]:.3g}){at}, {band}."
    )
    return {
        "held_out_chi2n": float(held_chi2n),
        "above_floor": bool(above),
        "channel": channels[c],
        **part,
        "worst_muscle": int(muscle),
        "equation_error_by_muscle": None
        if eq is None
        else {str(n): float(v) for n, v in zip(spec.muscle_numbers, eq, strict=True)},
        "worst_joint": joint,
        "worst_joint_name": spec.joint_names[joint - 1],
        "per_channel": {ch: float(v) for ch, v in zip(channels, per, strict=True)},
        "posture_joint": spec.joint_names[j],
        "by_posture": bins,
        "worst_posture": worst_bin,
        "by_band": bands,
        "band": band,
        "autocorrelation_time": tau,
        "line": line,
    }
