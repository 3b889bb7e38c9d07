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

How it is computed (the same loop in fewer array operations, since a search is ~50 of them per
epoch on matrices of 3–30 columns): the decoder's output layer is folded into the loss
(``FoldedLoss``: a candidate's loss needs only its last hidden layer), the gradient and the
Gauss-Newton system come from one residual Jacobian, the small system is solved by Cholesky, and
the loop stops as soon as an epoch keeps every problem's γ = 0 candidate with the state bit for
bit unchanged (the remaining epochs would recompute the same batch). The folding reassociates
float32 sums, so z differs from the term-by-term form by float32 rounding; the discrete choice of
the best candidate amplifies that as much as a 1e-6 change of z0 does (bench/README_PERFORMANCE.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from rmae.net import F32, NORM_EPS, RmaeNet
from rmae.params import ZSearchParams

_ZSEARCHPARAMS = ZSearchParams()


@dataclass
class NormTerm:
    """weight · ‖mask ⊗ (x·mat − target)‖ with x = out[..., lo:hi].

    ``target`` (P, q) or None (zero); ``mask`` (q,) or (P, q) or None; ``mat`` (P, hi−lo, q)
    or None. ``below_only``: only entries under their target count (a one-sided bound,
    weight · ‖min(0, x − target)‖), e.g. no planned tension under what the muscle can hold.
    """

    lo: int
    hi: int
    weight: float
    target: np.ndarray | None = None
    mask: np.ndarray | None = None
    mat: np.ndarray | None = None
    below_only: bool = False

    def residual(self, out: np.ndarray) -> np.ndarray:
        """(P, K, q) residual for decoder outputs ``out`` (P, K, n_out)."""
        x = out[..., self.lo : self.hi]
        if self.mat is not None:
            x = x @ self.mat
        if self.target is not None:
            x = x - self.target[:, None, :]
        if self.mask is not None:
            x = x * (self.mask if self.mask.ndim == 1 else self.mask[:, None, :])
        if self.below_only:
            x = np.minimum(x, 0.0)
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

    @property
    def size(self) -> int:
        """q, the length of the residual."""
        return self.hi - self.lo if self.mat is None else int(self.mat.shape[2])

    def fold_into(self, W5: np.ndarray, b5: np.ndarray, A: np.ndarray, d: np.ndarray) -> None:
        """Writes A (P, h, q) and d (P, q) such that residual = h·A + d when out = h·W5 + b5."""
        Wt, bt = W5[:, self.lo : self.hi], b5[self.lo : self.hi]
        if self.mat is not None:
            Wt, bt = Wt @ self.mat, bt @ self.mat
        if self.target is not None:
            bt = bt - self.target
        if self.mask is not None:
            Wt = Wt * (self.mask if self.mask.ndim == 1 else self.mask[:, None, :])
            bt = bt * self.mask
        A[...] = Wt
        d[...] = bt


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


@lru_cache(maxsize=32)
def _segments(sizes: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """S (Q, T) summing each term's squared residual entries, and Sᵀ."""
    S = np.zeros((sum(sizes), len(sizes)), dtype=F32)
    lo = 0
    for k, q in enumerate(sizes):
        S[lo : lo + q, k] = 1.0
        lo += q
    return S, S.T.copy()


class FoldedLoss:
    """All terms as one residual R = h₂·A + d (P, Q) of the decoder's last hidden layer h₂.

    Every term is affine in the decoder output out = h₂·W₅ + b₅, so the output layer folds into
    the loss once per search (``NormTerm.fold``) and a candidate's loss never needs its output.
    R is cut into T segments, one per term; any number of terms costs the same few operations.
    """

    def __init__(self, terms: list[NormTerm], W5: np.ndarray, b5: np.ndarray, P: int) -> None:
        sizes = tuple(t.size for t in terms)
        self.A = np.empty((P, W5.shape[0], sum(sizes)), dtype=F32)  # (P, h, Q)
        self.d = np.empty((P, sum(sizes)), dtype=F32)  # (P, Q)
        lo = 0
        for t, q in zip(terms, sizes, strict=True):
            t.fold_into(W5, b5, self.A[:, :, lo : lo + q], self.d[:, lo : lo + q])
            lo += q
        self.S, self.ST = _segments(sizes)
        self.w = np.asarray([t.weight for t in terms], dtype=F32)
        # entries of one-sided terms: clipped at 0 from above, so they count only when negative
        flags = [np.full(q, t.below_only) for t, q in zip(terms, sizes, strict=True)]
        self.below = np.flatnonzero(np.concatenate(flags)) if flags else np.zeros(0, np.intp)

    def residual(self, h2: np.ndarray) -> np.ndarray:
        """R (P, K, Q) for last hidden activations ``h2`` (P, K, h)."""
        R: np.ndarray = h2 @ self.A + self.d[:, None, :]
        return self.clip(R)

    def clip(self, R: np.ndarray) -> np.ndarray:
        """One-sided entries of R (…, Q) set to min(·, 0), in place."""
        if self.below.size:
            R[..., self.below] = np.minimum(R[..., self.below], 0.0)
        return R

    def inactive_t(self, JT: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Zeroes, in place, the columns of (∂R/∂z)ᵀ (…, n_z, Q) whose one-sided entry of R
        (…, Q) is inactive (at 0): the Gauss-Newton system must not see a bound that holds."""
        if self.below.size:
            live = (R[..., self.below] < 0.0).astype(F32)
            JT[..., self.below] *= live[..., None, :]
        return JT

    def norms(self, R: np.ndarray) -> np.ndarray:
        """Each term's norm (…, T), before its weight, from residuals (…, Q)."""
        n: np.ndarray = np.sqrt((R * R) @ self.S + F32(NORM_EPS))
        return n

    def irls_weights(self, n: np.ndarray) -> np.ndarray:
        """IRLS weight per residual entry (P, Q) from the term norms (P, T)."""
        a: np.ndarray = (self.w / n) @ self.ST
        return a


def residual_jacobian_t(net: RmaeNet, h1: np.ndarray, h2: np.ndarray, A: np.ndarray) -> np.ndarray:
    """(∂R/∂z)ᵀ (P, n_z, Q) at activations (h1, h2) (P, ·), ``A`` from ``FoldedLoss``."""
    B = net.W[3] * (1.0 - h1 * h1)[:, None, :]  # (P, nz, 30)
    B = (B @ net.W[4]) * (1.0 - h2 * h2)[:, None, :]  # (P, nz, 200)
    JT: np.ndarray = B @ A
    return JT


@lru_cache(maxsize=8)
def _coefficients(params: ZSearchParams) -> tuple[np.ndarray, np.ndarray]:
    """(−γ (N_batch,), Gauss-Newton scales) of one epoch's candidates."""
    neg_gammas = -np.linspace(0.0, params.gamma_max, params.n_batch, dtype=F32)
    return neg_gammas, np.asarray(params.gn_scales if params.gauss_newton else (), dtype=F32)


@lru_cache(maxsize=1)
def _dposv() -> Callable[..., tuple[np.ndarray, np.ndarray, int]]:
    # imported on first use: scipy.linalg costs ~0.2 s to import and most users never search
    from scipy.linalg.lapack import dposv

    return dposv  # type: ignore[no-any-return]


@dataclass
class SearchResult:
    z: np.ndarray  # (P, n_z)
    out: np.ndarray  # (P, n_out) decoder output at z
    loss: np.ndarray  # (P,)
    loss_start: np.ndarray  # (P,)


def _unchanged(best: np.ndarray, old: tuple[np.ndarray, ...], new: tuple[np.ndarray, ...]) -> bool:
    """Every problem kept γ = 0 and the state the next epoch reads is bit for bit the same."""
    return not best.any() and all(np.array_equal(a, b) for a, b in zip(old, new, strict=True))


def _gn_step(JA: np.ndarray, JT: np.ndarray, g: np.ndarray, damping: float) -> np.ndarray:
    """Damped Gauss-Newton step δ (P, n_z) = −(JᵀAJ + λI)⁻¹ g, λ = damping · trace / n_z.

    The float64 system is solved by LAPACK's Cholesky (``dposv``, ~2 µs) per problem instead of
    ``np.linalg.solve`` (LU, ~16 µs of wrapper per call on 3–15-dim systems); a matrix that is
    not numerically positive definite goes through ``np.linalg.solve``. Many problems at once
    take one batched ``np.linalg.solve``.
    """
    P, nz = g.shape
    if P > 8:
        H = (JA @ np.swapaxes(JT, 1, 2)).astype(np.float64)
        diag = H.reshape(P, nz * nz)[:, :: nz + 1]  # a view: λ is added in place
        diag += (damping * diag.sum(axis=1) / nz + 1e-12)[:, None]
        step: np.ndarray = np.linalg.solve(H, -g[:, :, None].astype(np.float64))[:, :, 0]
        return step
    step = np.empty((P, nz), dtype=np.float64)
    for p in range(P):
        step[p] = _gn_one(JA[p], JT[p], g[p], damping)
    return step


def _gn_one(JA: np.ndarray, JT: np.ndarray, g: np.ndarray, damping: float) -> np.ndarray:
    """``_gn_step`` of one problem: JA, JT (n_z, Q), g (n_z,)."""
    nz = g.shape[0]
    H = (JA @ JT.T).astype(np.float64)
    diag = H.reshape(nz * nz)[:: nz + 1]  # a view: λ is added in place
    diag += damping * float(diag.sum()) / nz + 1e-12
    _, x, info = _dposv()(H, g)
    if info != 0:
        x = np.linalg.solve(H, g.astype(np.float64))
    step: np.ndarray = np.negative(x, out=x)
    return step


def search(
    net: RmaeNet, z0: np.ndarray, terms: list[NormTerm], params: ZSearchParams = _ZSEARCHPARAMS
) -> SearchResult:
    """Runs the z-update loop from ``z0`` (P, n_z) on the sum of ``terms``.

    The batch of an epoch is z + C·(g, δ): C holds −γ/|g| for the paper's candidates and the
    Gauss-Newton scales for the others. An epoch in which every problem keeps its γ = 0
    candidate leaves z, and with it everything the next epoch computes, unchanged; the loop then
    stops early with the result the remaining epochs would have returned.
    """
    P, nz = z0.shape
    loss_fn = FoldedLoss(active(terms), net.W[5], net.b[5], P)
    if P == 1:
        return _search_one(net, z0, loss_fn, params)
    W3, b3, W4, b4 = net.W[3], net.b[3], net.W[4], net.b[4]
    neg_gammas, scales = _coefficients(params)
    nk, K = neg_gammas.size, neg_gammas.size + scales.size
    coef = np.zeros((P, K, 2), dtype=F32)
    coef[:, nk:, 1] = scales
    dirs = np.zeros((P, 2, nz), dtype=F32)  # (g, δ) per problem
    rows = np.arange(P) * K
    z = z0.astype(F32, copy=True)
    h1, h2, _ = net.decode_acts(z)
    R = loss_fn.residual(h2[:, None, :])[:, 0, :]
    n = loss_fn.norms(R)
    loss_start = loss = n @ loss_fn.w
    cand = np.empty((P, K, nz), dtype=F32)
    flat = cand.reshape(P * K, nz)
    g_norm = np.empty((P, 1), dtype=F32)
    for _ in range(params.epochs):
        JT = loss_fn.inactive_t(residual_jacobian_t(net, h1, h2, loss_fn.A), R)  # (P, nz, Q)
        JA = JT * loss_fn.irls_weights(n)[:, None, :]
        g = (JA @ R[:, :, None])[:, :, 0]  # ∂L/∂z
        dirs[:, 0] = g
        np.sqrt((g * g).sum(axis=1, keepdims=True), out=g_norm)
        g_norm += F32(1e-12)
        np.divide(neg_gammas, g_norm, out=coef[:, :nk, 0])
        if nk < K:
            dirs[:, 1] = _gn_step(JA, JT, g, params.gn_damping)
        np.add(z[:, None, :], coef @ dirs, out=cand)
        H1 = np.tanh(flat @ W3 + b3)
        H2 = np.tanh(H1 @ W4 + b4)
        RR = loss_fn.residual(H2.reshape(P, K, -1))  # (P, K, Q)
        NN = loss_fn.norms(RR)
        vals = NN @ loss_fn.w
        best = vals.argmin(axis=1)
        pick = rows + best
        state = (h1, h2, R, n)
        z, h1, h2 = flat[pick], H1[pick], H2[pick]
        R, n = RR.reshape(P * K, -1)[pick], NN.reshape(P * K, -1)[pick]
        loss = vals.min(axis=1)
        if _unchanged(best, state, (h1, h2, R, n)):
            break
    out = h2 @ net.W[5] + net.b[5]
    return SearchResult(z, out, loss, loss_start)


def _search_one(
    net: RmaeNet, z0: np.ndarray, loss_fn: FoldedLoss, params: ZSearchParams
) -> SearchResult:
    """``search`` for one problem (the services' case) on 1-D and 2-D arrays.

    The same steps as the batched loop; without the problem axis each of an epoch's ~45 array
    operations is cheaper (no broadcasting over P, no gathers: the best candidate is a row).
    """
    W3, b3, W4, b4 = net.W[3], net.b[3], net.W[4], net.b[4]
    A, d, S, ST, w = loss_fn.A[0], loss_fn.d[0], loss_fn.S, loss_fn.ST, loss_fn.w
    neg_gammas, scales = _coefficients(params)
    nk, K, nz = neg_gammas.size, neg_gammas.size + scales.size, z0.shape[1]
    coef = np.zeros((K, 2), dtype=F32)
    coef[nk:, 1] = scales
    dirs = np.zeros((2, nz), dtype=F32)  # (g, δ)
    cand = np.empty((K, nz), dtype=F32)
    z = z0[0].astype(F32, copy=True)
    h1 = np.tanh(z @ W3 + b3)
    h2 = np.tanh(h1 @ W4 + b4)
    R = loss_fn.clip(h2 @ A + d)
    n = np.sqrt((R * R) @ S + F32(NORM_EPS))
    loss_start = loss = n @ w
    for _ in range(params.epochs):
        B = W3 * (1.0 - h1 * h1)  # (nz, 30)
        B = (B @ W4) * (1.0 - h2 * h2)  # (nz, 200)
        JT = loss_fn.inactive_t(B @ A, R)  # (nz, Q) = (∂R/∂z)ᵀ
        JA = JT * ((w / n) @ ST)
        g = JA @ R  # ∂L/∂z
        dirs[0] = g
        np.divide(neg_gammas, math.sqrt(g @ g) + 1e-12, out=coef[:nk, 0])
        if nk < K:
            dirs[1] = _gn_one(JA, JT, g, params.gn_damping)
        np.matmul(coef, dirs, out=cand)
        cand += z
        H1 = np.tanh(cand @ W3 + b3)
        H2 = np.tanh(H1 @ W4 + b4)
        RR = loss_fn.clip(H2 @ A + d)  # (K, Q)
        NN = np.sqrt((RR * RR) @ S + F32(NORM_EPS))
        vals = NN @ w
        b = int(vals.argmin())
        state = (h1, h2, R, n)
        z, h1, h2, R, n, loss = cand[b].copy(), H1[b], H2[b], RR[b], NN[b], vals[b]
        if b == 0 and _unchanged(np.zeros(1), state, (h1, h2, R, n)):
            break
    out = h2 @ net.W[5] + net.b[5]
    return SearchResult(z[None], out[None], np.asarray([loss]), np.asarray([loss_start]))
