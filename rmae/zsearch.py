"""The latent z-update loop of the paper, batched, with analytic gradients through the decoder.

Every z-search loss here (L_control, L'_control, L_estimate, L_verify) is a weighted sum of L2
norms (the paper's ‖·‖₂, not squared) of affine functions of the decoder output (θ, f, l).
``NormTerm`` describes one such norm. ``search`` runs N_epoch iterations of: gradient g = ∂L/∂z at
the current z, N_batch candidates z − γ g/|g| with γ evenly spaced in [0, γ_max] (γ = 0 included,
so the loss never rises), all candidates decoded in one batch, the best one kept.

With ``ZSearchParams.gauss_newton`` (default on) each batch also holds a few candidates along the
Gauss-Newton step of the same loss (norms reweighted as in IRLS, the decoder Jacobian computed
analytically). The paper's candidates alone stall: a heavy term such as w5‖f_i‖ has a kink at
zero where −g/|g| stops being a descent direction, and the smallest nonzero γ (γ_max/9 ≈ 0.056)
is large against the spread of this network's latent codes (~0.3), so the loop freezes after one
or two epochs. The extra candidates only add choices: the loss still never rises, and the best
candidate of the batch is still the one kept. P independent problems are solved together.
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

    def out_jacobian(self, P: int, n_out: int) -> np.ndarray:
        """∂residual/∂out (P, q, n_out): constant, since the term is affine in the output."""
        n = self.hi - self.lo
        if self.mat is None:
            base = np.broadcast_to(np.eye(n, dtype=F32), (P, n, n))
        else:
            base = np.swapaxes(self.mat, 1, 2)
        E = np.zeros((P, base.shape[1], n_out), dtype=F32)
        E[:, :, self.lo : self.hi] = base
        if self.mask is not None:
            E *= self.mask[..., :, None] if self.mask.ndim == 2 else self.mask[None, :, None]
        return E


def active(terms: list[NormTerm]) -> list[NormTerm]:
    """Drops terms whose mask is all zero (e.g. w4‖f_i‖ when nothing is ruptured)."""
    return [t for t in terms if t.weight != 0.0 and (t.mask is None or bool(np.any(t.mask)))]


def total(terms: list[NormTerm], out: np.ndarray) -> np.ndarray:
    """Loss (P, K) for decoder outputs (P, K, n_out) (reference form, term by term)."""
    acc = terms[0].value(out)
    for t in terms[1:]:
        acc = acc + t.value(out)
    return acc


def gradient(terms: list[NormTerm], out: np.ndarray) -> np.ndarray:
    """∂L/∂out (P, n_out) (reference form, term by term)."""
    g_out = np.zeros_like(out)
    for t in terms:
        t.add_grad(out, g_out)
    return g_out


class StackedLoss:
    """All terms as one affine residual R = E·out − c (P, Q) cut into T segments.

    Evaluating any number of terms then costs the same few array operations.
    """

    def __init__(self, terms: list[NormTerm], P: int, n_out: int) -> None:
        Es = [t.out_jacobian(P, n_out) for t in terms]
        self.E = np.concatenate(Es, axis=1)
        cs = []
        for t in terms:
            zero = np.zeros((P, 1, n_out), dtype=F32)
            cs.append(-t.residual(zero)[:, 0, :])  # residual at out = 0 is −c
        self.c = np.concatenate(cs, axis=1).astype(F32)
        sizes = [E.shape[1] for E in Es]
        self.S = np.zeros((sum(sizes), len(terms)), dtype=F32)
        lo = 0
        for k, q in enumerate(sizes):
            self.S[lo : lo + q, k] = 1.0
            lo += q
        self.w = np.asarray([t.weight for t in terms], dtype=F32)
        self.Et = np.swapaxes(self.E, 1, 2).copy()

    def values(self, out: np.ndarray) -> np.ndarray:
        """Loss (P, K) for outputs (P, K, n_out)."""
        R = out @ self.Et - self.c[:, None, :]
        v: np.ndarray = np.sqrt((R * R) @ self.S + F32(NORM_EPS)) @ self.w
        return v

    def linearise(self, out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual (P, Q) and IRLS weight per residual entry (P, Q) at outputs (P, n_out)."""
        R = (out[:, None, :] @ self.Et)[:, 0, :] - self.c
        a = self.w / np.sqrt((R * R) @ self.S + F32(NORM_EPS))
        return R, a @ self.S.T


def decoder_jacobian(net: RmaeNet, h1: np.ndarray, h2: np.ndarray) -> np.ndarray:
    """∂out/∂z (P, n_out, n_z) at the activations of ``decode_acts``."""
    W = net.W
    A = W[3][None] * (1.0 - h1 * h1)[:, None, :]  # (P, nz, 30)
    B = (A @ W[4]) * (1.0 - h2 * h2)[:, None, :]  # (P, nz, 200)
    return np.swapaxes(B @ W[5], 1, 2)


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
    P, nz = z0.shape
    loss_fn = StackedLoss(active(terms), P, net.n_out)
    steps = np.linspace(0.0, params.gamma_max, params.n_batch, dtype=F32)[None, :, None]
    gn = np.asarray(params.gn_scales if params.gauss_newton else (), dtype=F32)[None, :, None]
    nk, K = steps.shape[1], steps.shape[1] + gn.shape[1]
    rows = np.arange(P) * K
    eye = np.eye(nz)
    z = z0.astype(F32, copy=True)
    h1, h2, out = net.decode_acts(z)
    loss_start = loss_fn.values(out[:, None, :])[:, 0]
    loss = loss_start
    cand = np.empty((P, K, nz), dtype=F32)
    for _ in range(params.epochs):
        J = decoder_jacobian(net, h1, h2)  # (P, n_out, nz)
        R, a = loss_fn.linearise(out)
        Jq = loss_fn.E @ J  # (P, Q, nz)
        JqT = np.swapaxes(Jq, 1, 2)
        g = (JqT @ (a * R)[:, :, None])[:, :, 0]  # ∂L/∂z
        gn_dir = g / (np.sqrt((g * g).sum(axis=1, keepdims=True)) + F32(1e-12))
        cand[:, :nk] = z[:, None, :] - steps * gn_dir[:, None, :]
        if nk < K:
            H = (JqT @ (a[:, :, None] * Jq)).astype(np.float64)
            lam = params.gn_damping * np.trace(H, axis1=1, axis2=2) / nz + 1e-12
            delta = -np.linalg.solve(H + lam[:, None, None] * eye, g[:, :, None].astype(np.float64))
            cand[:, nk:] = z[:, None, :] + gn * delta[:, None, :, 0].astype(F32)
        flat = cand.reshape(P * K, nz)
        H1, H2, OUT = net.decode_acts(flat)
        vals = loss_fn.values(OUT.reshape(P, K, -1))
        best = vals.argmin(axis=1)
        pick = rows + best
        z, h1, h2, out = flat[pick], H1[pick], H2[pick], OUT[pick]
        loss = vals[np.arange(P), best]
    return SearchResult(z, out, loss, loss_start)
