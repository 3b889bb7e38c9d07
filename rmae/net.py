"""The RMAE network as plain float32 numpy: batched forward passes, analytic gradients, Adam.

Units (D+2M+3, 200, 30, D+M, 30, 200, D+2M); tanh after every layer but the last. The first three
linear layers are the encoder ((θ, f, l, mask) → z), the last three the decoder (z → (θ, f, l)).
All arrays here are in network units (see rmae.units). The weights live in one flat float32 buffer
so that an optimiser step is a handful of vector operations; ``W[k]`` (in, out) and ``b[k]`` are
views into it. rmae.torch_ref holds the same function in torch; tests compare the two.
"""

from __future__ import annotations

import math

import numpy as np

from rmae.errors import RmaeInputError

F32 = np.float32
HIDDEN = (200, 30)
# Norms carry a tiny epsilon so their gradient at exactly zero is 0 rather than NaN.
NORM_EPS = 1e-12
# mask order: (θ, f, l) given
MASKS = {"i": (1.0, 1.0, 0.0), "ii": (0.0, 1.0, 1.0), "iii": (1.0, 0.0, 1.0)}
MASK_TABLE = np.array([MASKS["i"], MASKS["ii"], MASKS["iii"]], dtype=np.float32)


def layer_sizes(D: int, M: int) -> tuple[int, ...]:
    return (D + 2 * M + 3, HIDDEN[0], HIDDEN[1], D + M, HIDDEN[1], HIDDEN[0], D + 2 * M)


def _blocks(flat: np.ndarray, shapes: list[tuple[int, int]]) -> list[np.ndarray]:
    """(in + 1, out) views [W; b] of each layer into a flat buffer laid out W₀, b₀, W₁, b₁, …"""
    out, off = [], 0
    for a, b in shapes:
        out.append(flat[off : off + (a + 1) * b].reshape(a + 1, b))
        off += (a + 1) * b
    return out


class RmaeNet:
    """Weights plus the batched computations every RMAE algorithm is made of."""

    def __init__(self, D: int, M: int, flat: np.ndarray | None = None) -> None:
        if D < 1 or M < 1:
            raise RmaeInputError(f"D and M must be >= 1, got D={D}, M={M}")
        self.D, self.M = int(D), int(M)
        self.sizes = layer_sizes(self.D, self.M)
        shapes = [(a, b) for a, b in zip(self.sizes[:-1], self.sizes[1:], strict=True)]
        n = sum(a * b + b for a, b in shapes)
        if flat is None:
            flat = np.zeros(n, dtype=F32)
        flat = np.ascontiguousarray(flat, dtype=F32)
        if flat.shape != (n,):
            raise RmaeInputError(f"weights: expected {n} float32 values, got {flat.shape}")
        self.flat = flat
        self.W: list[np.ndarray] = []
        self.b: list[np.ndarray] = []
        self.Wb = _blocks(flat, shapes)  # [W; b] (in + 1, out): b is stored right after W
        for Wb in self.Wb:
            self.W.append(Wb[:-1])
            self.b.append(Wb[-1])
        self._shapes = shapes
        self._variants: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._physical: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self._gviews: tuple[np.ndarray, list[np.ndarray]] | None = None
        self._acts: dict[int, list[np.ndarray]] = {}
        # S sums each part's squared errors (θ, f, l); Sᵀ spreads a per-part scale back
        self._S = np.zeros((self.n_out, 3), dtype=F32)
        for k, (lo, hi) in enumerate(((0, D), (D, D + M), (D + M, D + 2 * M))):
            self._S[lo:hi, k] = 1.0
        self._ST = self._S.T.copy()

    # ----------------------------------------------------------------- construction
    @classmethod
    def initialised(cls, D: int, M: int, rng: np.random.Generator) -> RmaeNet:
        """Uniform(±1/sqrt(fan_in)) weights and biases, as torch.nn.Linear does."""
        net = cls(D, M)
        for W, b in zip(net.W, net.b, strict=True):
            bound = 1.0 / np.sqrt(W.shape[0])
            W[...] = rng.uniform(-bound, bound, W.shape)
            b[...] = rng.uniform(-bound, bound, b.shape)
        return net

    def copy(self) -> RmaeNet:
        return RmaeNet(self.D, self.M, self.flat.copy())

    def changed(self) -> None:
        """Call after writing into ``flat``: drops the cached per-mask input layers."""
        self._variants.clear()
        self._physical.clear()

    @property
    def n_in(self) -> int:
        return self.sizes[0]

    @property
    def n_z(self) -> int:
        return self.D + self.M

    @property
    def n_out(self) -> int:
        return self.D + 2 * self.M

    # ----------------------------------------------------------------- layout helpers
    def split(self, out: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        D, M = self.D, self.M
        return out[..., :D], out[..., D : D + M], out[..., D + M :]

    def make_input(
        self, theta: np.ndarray, f: np.ndarray, l: np.ndarray, mask: np.ndarray
    ) -> np.ndarray:
        """(B, D+2M+3) rows (θ·m_θ, f·m_f, l·m_l, mask) from (B, ·) parts and (B, 3) masks."""
        D, M = self.D, self.M
        x = np.empty((theta.shape[0], self.n_in), dtype=F32)
        x[:, :D] = theta * mask[:, 0:1]
        x[:, D : D + M] = f * mask[:, 1:2]
        x[:, D + M : D + 2 * M] = l * mask[:, 2:3]
        x[:, D + 2 * M :] = mask
        return x

    def _variant(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Input layer restricted to the given parts, with the mask folded into the bias."""
        cached = self._variants.get(name)
        if cached is not None:
            return cached
        D, M = self.D, self.M
        W0, b0 = self.W[0], self.b[0]
        rows = {
            "i": np.r_[0:D, D : D + M],
            "ii": np.r_[D : D + 2 * M],
            "iii": np.r_[0:D, D + M : D + 2 * M],
        }[name]
        mask = np.asarray(MASKS[name], dtype=F32)
        entry = (np.ascontiguousarray(W0[rows]), (b0 + mask @ W0[D + 2 * M :]).astype(F32))
        self._variants[name] = entry
        return entry

    def _physical_layers(
        self, name: str, scales: tuple[np.ndarray, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Mask ``name``'s input layer with the unit scales of its inputs folded into its rows,
        and the output layer with the inverse output scales folded into its columns."""
        cached = self._physical.get(name)
        if cached is not None:
            return cached
        in_scale, out_scale = scales
        W0, b0 = self._variant(name)
        entry = (
            np.ascontiguousarray(W0 * in_scale[:, None].astype(F32)),
            b0,
            np.ascontiguousarray(self.W[5] * out_scale[None, :].astype(F32)),
            (self.b[5] * out_scale).astype(F32),
        )
        self._physical[name] = entry
        return entry

    def forward_physical(
        self, name: str, x: np.ndarray, scales: tuple[np.ndarray, np.ndarray]
    ) -> np.ndarray | None:
        """One frame through encoder (mask ``name``) and decoder, physical units in and out:
        ``x`` is the variant's two parts concatenated; ``scales`` are the network
        units per physical unit of ``x`` and of the output (rmae.infer keeps them).

        None when ``x`` is not finite: a NaN or an inf in any x_i makes every element of
        x @ W0 NaN or inf (inf · 0 is NaN), so the first element of that product tells, at no
        extra cost (a finite x past ~1e37 that overflows it reads as not finite too)."""
        cached = self._physical.get(name)
        W0, b0, W5, b5 = cached if cached is not None else self._physical_layers(name, scales)
        W, b = self.W, self.b
        s = x @ W0
        if not math.isfinite(s[0]):
            return None
        h = np.tanh(s + b0)
        h = np.tanh(h @ W[1] + b[1])
        h = np.tanh(h @ W[2] + b[2])
        h = np.tanh(h @ W[3] + b[3])
        h = np.tanh(h @ W[4] + b[4])
        out: np.ndarray = h @ W5 + b5
        return out

    # ----------------------------------------------------------------- forward passes
    def encode_input(self, x: np.ndarray) -> np.ndarray:
        W, b = self.W, self.b
        h = np.tanh(x @ W[0] + b[0])
        h = np.tanh(h @ W[1] + b[1])
        z: np.ndarray = np.tanh(h @ W[2] + b[2])
        return z

    def encode_parts(self, name: str, a: np.ndarray, c: np.ndarray) -> np.ndarray:
        """z from the two given parts of mask ``name``: i (θ, f), ii (f, l), iii (θ, l)."""
        W0, b0 = self._variant(name)
        na = a.shape[-1]
        h = np.tanh(a @ W0[:na] + c @ W0[na:] + b0)
        h = np.tanh(h @ self.W[1] + self.b[1])
        z: np.ndarray = np.tanh(h @ self.W[2] + self.b[2])
        return z

    def decode(self, z: np.ndarray) -> np.ndarray:
        W, b = self.W, self.b
        h = np.tanh(z @ W[3] + b[3])
        h = np.tanh(h @ W[4] + b[4])
        out: np.ndarray = h @ W[5] + b[5]
        return out

    def decode_acts(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Decoder output plus the two hidden activations its gradient needs."""
        W, b = self.W, self.b
        h1 = np.tanh(z @ W[3] + b[3])
        h2 = np.tanh(h1 @ W[4] + b[4])
        return h1, h2, h2 @ W[5] + b[5]

    def decode_vjp(self, h1: np.ndarray, h2: np.ndarray, g_out: np.ndarray) -> np.ndarray:
        """∂L/∂z from ∂L/∂out through the decoder (rows independent)."""
        W = self.W
        g = (g_out @ W[5].T) * (1.0 - h2 * h2)
        g = (g @ W[4].T) * (1.0 - h1 * h1)
        g_z: np.ndarray = g @ W[3].T
        return g_z

    def forward(self, x: np.ndarray) -> np.ndarray:
        return self.decode(self.encode_input(x))

    # ----------------------------------------------------------------- training
    def loss_and_grad(
        self,
        x: np.ndarray,
        target: np.ndarray,
        w_out: np.ndarray,
        l_keep: np.ndarray,
        out: np.ndarray | None = None,
    ) -> tuple[float, np.ndarray]:
        """Mean over rows of w_θ‖Δθ‖ + w_f‖Δf‖ + w_l‖l_keep⊗Δl‖ and its gradient (flat).

        ``w_out`` is (w_θ, w_f, w_l); ``l_keep``, a 0/1 mask (M,) or (B, M), drops l terms.
        ``out``, a float32 buffer of the weights' size, receives the gradient (an online update
        reuses one). Every activation carries a trailing column of ones, so each layer is one
        matmul with its [W; b] block, and each layer's weight and bias gradients are one matmul
        into the gradient's [W; b] block; buffers are kept per batch size, as this runs thousands
        of times on 10-row batches where the cost of a numpy call outweighs its arithmetic.
        """
        acts = self._activations(x.shape[0])
        acts[0][:, :-1] = x
        for k in range(5):
            h = acts[k + 1][:, :-1]
            np.matmul(acts[k], self.Wb[k], out=h)
            np.tanh(h, out=h)
        diff = acts[5] @ self.Wb[5]
        diff -= target
        lo = self.D + self.M
        diff[:, lo:] *= l_keep  # zero stays zero below: no second mask on the gradient
        norm = (diff * diff) @ self._S  # (B, 3): ‖Δθ‖², ‖Δf‖², ‖Δl‖²
        norm += NORM_EPS
        np.sqrt(norm, out=norm)
        inv_b = 1.0 / x.shape[0]
        total = float((norm @ w_out).sum()) * inv_b
        scale = (w_out * inv_b) / norm
        g = diff
        g *= scale @ self._ST
        grad = np.empty_like(self.flat) if out is None else out
        gWb = self._grad_views(grad)
        for k in range(5, -1, -1):
            np.matmul(acts[k].T, g, out=gWb[k])
            if k:
                a = acts[k][:, :-1]
                deriv = a * a
                np.subtract(1.0, deriv, out=deriv)
                g = g @ self.W[k].T
                g *= deriv
        return total, grad

    def _activations(self, B: int) -> list[np.ndarray]:
        """Per-layer (B, in + 1) buffers whose last column is ones (kept per batch size)."""
        acts = self._acts.get(B)
        if acts is None:
            acts = [np.ones((B, a + 1), dtype=F32) for a, _ in self._shapes]
            self._acts[B] = acts
        return acts

    def _grad_views(self, buf: np.ndarray) -> list[np.ndarray]:
        """[W; b]-shaped views into a gradient buffer (kept for the last buffer seen)."""
        if self._gviews is None or self._gviews[0] is not buf:
            if buf.shape != self.flat.shape or buf.dtype != F32 or not buf.flags.c_contiguous:
                raise RmaeInputError("gradient buffer: expected a contiguous float32 array")
            self._gviews = (buf, _blocks(buf, self._shapes))
        return self._gviews[1]


class Adam:
    """Adam on a flat float32 buffer, step for step the same update as torch.optim.Adam.

    The moments are kept divided by (1 − β): m' = β₁m' + g and v' = β₂v' + g², and the
    constant factors go into the step's scalars, so a step is ten passes over the weights,
    each into a kept buffer, instead of fourteen with eight temporaries.
    """

    def __init__(
        self, n: int, lr: float = 1e-3, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8
    ) -> None:
        self.lr, self.b1, self.b2, self.eps = lr, betas[0], betas[1], eps
        self.m = np.zeros(n, dtype=F32)  # m / (1 − β₁)
        self.v = np.zeros(n, dtype=F32)  # v / (1 − β₂)
        self._tmp = np.empty(n, dtype=F32)
        self.t = 0

    def step(self, params: np.ndarray, grad: np.ndarray) -> None:
        self.t += 1
        m, v, tmp = self.m, self.v, self._tmp
        m *= F32(self.b1)
        m += grad
        np.multiply(grad, grad, out=tmp)
        v *= F32(self.b2)
        v += tmp
        # torch: p −= lr/bc1 · m / (sqrt(v)/sqrt(bc2) + eps), with m = (1−β₁)m', v = (1−β₂)v';
        # divided through by the step size s = lr(1−β₁)/bc1, the denominator is
        # sqrt(v')·c + eps/s with c = sqrt(1−β₂)/(sqrt(bc2)·s)
        s = self.lr * (1.0 - self.b1) / (1.0 - self.b1**self.t)
        if s == 0.0:  # lr = 0: the moments advance, the weights stay
            return
        c = np.sqrt((1.0 - self.b2) / (1.0 - self.b2**self.t)) / s
        np.sqrt(v, out=tmp)
        tmp *= F32(c)
        tmp += F32(self.eps / s)
        np.divide(m, tmp, out=tmp)
        params -= tmp
