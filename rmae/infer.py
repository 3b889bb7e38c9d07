"""Physical-unit inference helpers: encode with a mask, decode, predict, the muscle Jacobian.

Inputs may be one vector or a (B, ·) batch; outputs follow (a single input gives 1-D outputs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmae import units, validate
from rmae.errors import RmaeInputError
from rmae.model import RmaeModel
from rmae.net import F32, RmaeNet

VARIANTS = ("i", "ii", "iii")


@dataclass(slots=True)
class Prediction:
    """Decoder output in physical units."""

    theta_rad: np.ndarray
    f_n: np.ndarray
    l_mm: np.ndarray


def split_out(net: RmaeNet, out: np.ndarray, single: bool = False) -> Prediction:
    th, f, l = units.state_from_net(*net.split(out))
    if single:
        th, f, l = th[0], f[0], l[0]
    return Prediction(th, f, l)


def net_inputs(
    model: RmaeModel, variant: str, theta_rad: object, f_n: object, l_mm: object
) -> tuple[np.ndarray, np.ndarray, bool]:
    """The two given parts of ``variant`` in network units, validated, as (B, ·) float32."""
    D, M = model.D, model.M
    if variant == "i":
        a, sa = validate.batch("theta_rad", theta_rad, D)
        c, sc = validate.batch("f_n", f_n, M)
        pair = (units.theta_to_net(a), units.f_to_net(c))
    elif variant == "ii":
        a, sa = validate.batch("f_n", f_n, M)
        c, sc = validate.batch("l_mm", l_mm, M)
        pair = (units.f_to_net(a), units.l_to_net(c))
    elif variant == "iii":
        a, sa = validate.batch("theta_rad", theta_rad, D)
        c, sc = validate.batch("l_mm", l_mm, M)
        pair = (units.theta_to_net(a), units.l_to_net(c))
    else:
        raise RmaeInputError(f"variant must be one of {VARIANTS}, got {variant!r}")
    validate.same_rows(first=a, second=c)
    return pair[0], pair[1], sa and sc


def encode(
    model: RmaeModel,
    variant: str,
    theta_rad: object = None,
    f_n: object = None,
    l_mm: object = None,
) -> np.ndarray:
    """Latent z (B, D+M) from the parts that mask ``variant`` gives (the third is ignored)."""
    a, c, single = net_inputs(model, variant, theta_rad, f_n, l_mm)
    z = model.net.encode_parts(variant, a, c)
    return z[0] if single else z


def decode(model: RmaeModel, z: object) -> Prediction:
    zz, single = validate.batch("z", z, model.D + model.M)
    return split_out(model.net, model.net.decode(zz.astype(F32)), single)


def _scales(D: int, M: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per variant: the network units per physical unit of its two inputs, and of the output."""
    th, f, l = (
        np.full(D, units.THETA_NET_PER_RAD),
        np.full(M, units.F_NET_PER_N),
        np.full(M, units.L_NET_PER_MM),
    )
    out = 1.0 / np.concatenate((th, f, l))
    return {"i": (np.r_[th, f], out), "ii": (np.r_[f, l], out), "iii": (np.r_[th, l], out)}


_SCALES: dict[tuple[int, int], dict[str, tuple[np.ndarray, np.ndarray]]] = {}


def _one_frame(model: RmaeModel, a: object, c: object, na: int) -> np.ndarray | None:
    """The two parts of one frame as a float32 vector, or None where the checked batch path
    must take the input (a batch, a wrong shape, a dtype that is not float: it names what is
    wrong). Finiteness is checked on the first layer's product (``RmaeNet.forward_physical``)."""
    if type(a) is not np.ndarray or type(c) is not np.ndarray:
        return None
    if a.shape != (na,) or c.shape != (model.M,) or a.dtype.kind != "f" or c.dtype.kind != "f":
        return None
    return np.concatenate((a, c), dtype=F32, casting="same_kind")


def predict(
    model: RmaeModel,
    variant: str,
    theta_rad: object = None,
    f_n: object = None,
    l_mm: object = None,
) -> Prediction:
    """h_dec(h_enc,variant(·)) in physical units."""
    D, M = model.D, model.M
    if variant == "ii":
        x = _one_frame(model, f_n, l_mm, M)
    elif variant == "i":
        x = _one_frame(model, theta_rad, f_n, D)
    elif variant == "iii":
        x = _one_frame(model, theta_rad, l_mm, D)
    else:
        x = None
    if x is not None:  # one frame: the unit scales are folded into the first and last layers
        scales = _SCALES.get((D, M)) or _SCALES.setdefault((D, M), _scales(D, M))
        out = model.net.forward_physical(variant, x, scales[variant])
        if out is not None:
            out = out.astype(np.float64)
            return Prediction(out[:D], out[D : D + M], out[D + M :])
    a, c, single = net_inputs(model, variant, theta_rad, f_n, l_mm)
    return split_out(model.net, model.net.decode(model.net.encode_parts(variant, a, c)), single)


def jacobian_net(net: RmaeNet, theta: np.ndarray, f: np.ndarray, dtheta: float) -> np.ndarray:
    """G (P, M, D) = ∂l/∂θ of h_dec,l(h_enc,i(θ, f)), forward differences, network units."""
    P, D, M = theta.shape[0], net.D, net.M
    th = np.repeat(theta[:, None, :], D + 1, axis=1)
    th[:, 1:, :] += F32(dtheta) * np.eye(D, dtype=F32)[None]
    ff = np.repeat(f[:, None, :], D + 1, axis=1)
    out = net.decode(net.encode_parts("i", th.reshape(-1, D), ff.reshape(-1, M)))
    l = out[:, D + M :].reshape(P, D + 1, M)
    return np.swapaxes((l[:, 1:, :] - l[:, :1, :]) / F32(dtheta), 1, 2)


def muscle_jacobian(
    model: RmaeModel, theta_rad: object, f_n: object, dtheta_rad: float = 0.01
) -> np.ndarray:
    """G = ∂l/∂θ [mm/rad], (M, D) or (B, M, D)."""
    validate.positive("dtheta_rad", dtheta_rad)
    a, c, single = net_inputs(model, "i", theta_rad, f_n, None)
    G = jacobian_net(model.net, a, c, dtheta_rad).astype(np.float64) / units.L_NET_PER_MM
    return G[0] if single else G
