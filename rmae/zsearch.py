"""The latent z-update loop of the paper, batched, with analytic gradients through the decoder.

Every z-search loss here (L_control, L'_control, L_estimate, L_verify) is a weighted sum of L2
norms (not squared: the paper's ‖·‖₂) of affine functions of the decoder output (θ, f, l).
``NormTerm`` describes one such norm; ``search`` runs N_epoch iterations of: gradient g = ∂L/∂z
at the current z, N_batch candidates z − γ g/|g| with γ evenly spaced in [0, γ_max] (γ = 0
included, so the loss never rises), all candidates decoded in one batch, the best one kept.
P independent problems are solved together (arrays carry a leading P axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmae.net import F32, NORM_EPS, RmaeNet
from rmae.params import ZSearchParams

_ZSEARCHPARAMS = ZSearchParams()


@dataclass
class NormTerm:
    """weight · ‖mask ⊗ (x·mat − target)‖ with x = out[..., lo:hi].

    ``target`` (P, q) or None (zero); ``mask`` (q,) or (P, q) or None; ``mat`` (P, hi−lo, q)
    or None.
    """

    lo: int
    hi: int
    weight: float
    target: np.ndarray | None = None
    mask: np.ndarray | None = None
    mat: np.ndarray | None = None

    def residual(self, out: np.ndarray) -> np.ndarray:
        """(P, K, q) residual for decoder outputs ``out`` (P, K, n_out)."""
        x = out[..., self.lo : self.hi]
        if self.mat is not None:
            x = x @ self.mat
        if self.target is not None:
            x = x - self.target[:, None, :]
        if self.mask is not None:
            x = x * (self.mask if self.mask.ndim == 1 else self.mask[:, None, :])
        return x

    def value(self, out: np.ndarray) -> np.ndarray:
        d = self.residual(out)
        v: np.ndarray = self.weight * np.sqrt((d * d).sum(axis=-1) + NORM_EPS)
        return v

    def add_grad(self, out: np.ndarray, g_out: np.ndarray) -> None:
        """Adds ∂/∂out of this term at ``out`` (P, n_out) into ``g_out``."""
        d = self.residual(out[:, None, :])[:, 0, :]
        g = d * (self.weight / np.sqrt((d * d).sum(axis=-1, keepdims=True) + NORM_EPS))
        if self.mask is not None:
            g = g * self.mask
        if self.mat is not None:
            g = (g[:, None, :] @ np.swapaxes(self.mat, 1, 2))[:, 0, :]
        g_out[:, self.lo : self.hi] += g


def active(terms: list[NormTerm]) -> list[NormTerm]:
    """Drops terms whose mask is all zero (e.g. w4‖f_i‖ when nothing is ruptured)."""
    return [t for t in terms if t.weight != 0.0 and (t.mask is None or bool(np.any(t.mask)))]


def total(terms: list[NormTerm], out: np.ndarray) -> np.ndarray:
    """Loss (P, K) for decoder outputs (P, K, n_out)."""
    acc = terms[0].value(out)
    for t in terms[1:]:
        acc = acc + t.value(out)
    return acc


def gradient(terms: list[NormTerm], out: np.ndarray) -> np.ndarray:
    g_out = np.zeros_like(out)
    for t in terms:
        t.add_grad(out, g_out)
    return g_out


@dataclass
class SearchResult:
    z: np.ndarray  # (P, n_z)
    out: np.ndarray  # (P, n_out) decoder output at z
    loss: np.ndarray  # (P,)
    loss_start: np.ndarray  # (P,)


def search(
    net: RmaeNet, z0: np.ndarray, terms: list[NormTerm], params: ZSearchParams = _ZSEARCHPARAMS
) -> SearchResult:
    """Runs the z-update loop from ``z0`` (P, n_z) on the sum of ``terms``."""
    terms = active(terms)
    P, nz = z0.shape
    K = params.n_batch
    gammas = np.linspace(0.0, params.gamma_max, K, dtype=F32)[None, :, None]
    rows = np.arange(P) * K
    z = z0.astype(F32, copy=True)
    h1, h2, out = net.decode_acts(z)
    loss_start = total(terms, out[:, None, :])[:, 0]
    loss = loss_start
    for _ in range(params.epochs):
        g = net.decode_vjp(h1, h2, gradient(terms, out))
        g /= np.sqrt((g * g).sum(axis=1, keepdims=True)) + F32(1e-12)
        cand = (z[:, None, :] - gammas * g[:, None, :]).reshape(P * K, nz)
        H1, H2, OUT = net.decode_acts(cand)
        vals = total(terms, OUT.reshape(P, K, -1))
        best = vals.argmin(axis=1)
        pick = rows + best
        z, h1, h2, out = cand[pick], H1[pick], H2[pick], OUT[pick]
        loss = vals[np.arange(P), best]
    return SearchResult(z, out, loss, loss_start)
