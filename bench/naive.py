"""The naive baseline: every RMAE procedure as the paper's Chainer program would run it.

Plain torch eager, one operation at a time, the autograd graph always built (parameters require
grad, as Chainer Variables do), gradients by backpropagation, per-muscle and per-joint Python
loops where the procedure is written per element. Same inputs and outputs (physical units) as the
fast paths in rmae/, so the benchmark can both time the two and check that they agree.
"""

from __future__ import annotations

import numpy as np
import torch

from rmae import units
from rmae.model import RmaeModel
from rmae.net import MASK_TABLE
from rmae.params import ControlParams, DetectParams, EstimateParams, OnlineParams, ZSearchParams
from rmae.torch_ref import TorchRmae, norm, parts_loss
from rmae.training import masked_inputs

F32 = torch.float32
# The torque term's units follow rmae.controller: N·mm where rmae.units defines that scaling,
# otherwise the network-unit torque of the first version.
TAU_LOSS_PER_NM = getattr(units, "TORQUE_LOSS_PER_NM", units.TORQUE_NET_PER_NM)
GTF_LOSS_PER_NET = getattr(units, "GTF_LOSS_PER_NET", 1.0)


def _row(a: np.ndarray, scale: float) -> torch.Tensor:
    return torch.tensor(np.asarray(a, dtype=np.float32) * np.float32(scale))[None]


class NaiveRmae:
    """One model's network in torch with the paper's procedures written directly on it."""

    def __init__(self, model: RmaeModel) -> None:
        self.D, self.M = model.D, model.M
        self.mod = TorchRmae.from_net(model.net)

    def _enc(self, name: str, th: torch.Tensor, f: torch.Tensor, l: torch.Tensor) -> torch.Tensor:
        return self.mod.encode_variant(name, th, f, l)

    def _zeros(self, n: int) -> torch.Tensor:
        return torch.zeros(1, n, dtype=F32)

    # ------------------------------------------------------------------ inference
    def predict_ii(self, f_n: np.ndarray, l_mm: np.ndarray) -> np.ndarray:
        """h_dec(h_enc,ii(f, l)) in network units (1, D+2M)."""
        f, l = _row(f_n, units.F_NET_PER_N), _row(l_mm, units.L_NET_PER_MM)
        out = self.mod.decode(self._enc("ii", self._zeros(self.D), f, l))
        return out.detach().numpy()

    def estimate_a(
        self, f_n: np.ndarray, l_mm: np.ndarray, r: np.ndarray, theta_prev_rad: np.ndarray
    ) -> np.ndarray:
        D, M = self.D, self.M
        rr = torch.tensor(r, dtype=F32)
        f = _row(f_n, units.F_NET_PER_N) * rr
        l = _row(l_mm, units.L_NET_PER_MM)
        th_prev = _row(theta_prev_rad, units.THETA_NET_PER_RAD)
        l_pred = self.mod.decode(self._enc("i", th_prev, f, self._zeros(M)))[:, D + M :]
        l = l * rr + l_pred * (1.0 - rr)
        th = self.mod.decode(self._enc("ii", self._zeros(D), f, l))[:, :D]
        out: np.ndarray = th.detach().numpy()[0].astype(np.float64) / units.THETA_NET_PER_RAD
        return out

    # ------------------------------------------------------------------ z-update loop
    def _search(
        self, z: torch.Tensor, loss_fn: object, params: ZSearchParams
    ) -> tuple[torch.Tensor, torch.Tensor]:
        gammas = torch.linspace(0.0, params.gamma_max, params.n_batch, dtype=F32)[:, None]
        for _ in range(params.epochs):
            zz = z.clone().requires_grad_(True)
            loss = loss_fn(self.mod.decode(zz)).sum()  # type: ignore[operator]
            (g,) = torch.autograd.grad(loss, zz)
            g = g / (torch.sqrt((g * g).sum()) + 1e-12)
            cand = z - gammas * g
            vals = loss_fn(self.mod.decode(cand))  # type: ignore[operator]
            best = int(torch.argmin(vals))
            z = cand[best : best + 1].detach()
        return z, self.mod.decode(z)

    def control(
        self,
        theta_ref_rad: np.ndarray,
        f_cur_n: np.ndarray,
        tau_ref_nm: np.ndarray,
        r: np.ndarray,
        k_stiff_n_per_mm: float,
        f_bias_n: float,
        params: ControlParams,
    ) -> np.ndarray:
        """l_ref [mm] (M,): z-search on L'_control with G from per-joint finite differences."""
        D, M = self.D, self.M
        th = _row(theta_ref_rad, units.THETA_NET_PER_RAD)
        f = _row(f_cur_n, units.F_NET_PER_N)
        tau = _row(tau_ref_nm, TAU_LOSS_PER_NM)
        zl = self._zeros(M)
        base = self.mod.decode(self._enc("i", th, f, zl))[:, D + M :]
        cols = []
        for k in range(D):
            thk = th.clone()
            thk[0, k] = thk[0, k] + params.dtheta_rad
            lk = self.mod.decode(self._enc("i", thk, f, zl))[:, D + M :]
            cols.append((lk - base) / params.dtheta_rad)
        G = torch.stack(cols, dim=-1)[0].detach() * GTF_LOSS_PER_NET  # (M, D)
        broken = torch.tensor(1.0 - r, dtype=F32)
        any_broken = bool((r == 0).any())

        def loss(out: torch.Tensor) -> torch.Tensor:
            th_p, f_p = out[:, :D], out[:, D : D + M]
            val = params.w1 * norm(f_p) + params.w2 * norm(th_p - th)
            val = val + params.w3 * norm(f_p @ G + tau)
            if any_broken:
                val = val + params.w4 * norm(f_p * broken)
            return val

        z0 = self._enc("i", th, f, zl).detach()
        _, out = self._search(z0, loss, params.search)
        o = out.detach().numpy()[0].astype(np.float64)
        f_p = o[D : D + M] / units.F_NET_PER_N
        l_p = o[D + M :] / units.L_NET_PER_MM
        l_ref: np.ndarray = l_p - (f_p - f_bias_n) / k_stiff_n_per_mm
        return l_ref

    def estimate_a_prime(
        self, f_cur_n: np.ndarray, l_cur_mm: np.ndarray, r: np.ndarray, params: EstimateParams
    ) -> np.ndarray:
        D, M = self.D, self.M
        f = _row(f_cur_n, units.F_NET_PER_N)
        l = _row(l_cur_mm, units.L_NET_PER_MM)
        rr = torch.tensor(r, dtype=F32)
        any_broken, any_intact = bool((r == 0).any()), bool((r > 0).any())

        def loss(out: torch.Tensor) -> torch.Tensor:
            f_p, l_p = out[:, D : D + M], out[:, D + M :]
            val = torch.zeros(out.shape[0], dtype=F32)
            if any_broken:
                val = val + params.w5 * norm(f_p * (1.0 - rr))
            if any_intact:
                val = val + params.w6 * norm((f_p - f) * rr) + params.w7 * norm((l_p - l) * rr)
            return val

        z0 = self._enc("ii", self._zeros(D), f, l).detach()
        _, out = self._search(z0, loss, params.search)
        return out.detach().numpy()[0, :D].astype(np.float64) / units.THETA_NET_PER_RAD


class NaiveOnline:
    """The online update with torch's Adam and autograd, minibatch by minibatch."""

    def __init__(self, naive: NaiveRmae, params: OnlineParams, r: np.ndarray, seed: int) -> None:
        self.n, self.params, self.r = naive, params, np.asarray(r, dtype=np.float32)
        self.rng = np.random.default_rng(seed)
        self.opt = torch.optim.Adam(naive.mod.parameters(), lr=params.lr)
        self.data: list[np.ndarray] = []
        w = params.weights
        self.w = (w.w_theta, w.w_f, w.w_l)

    def add(self, theta_rad: np.ndarray, f_n: np.ndarray, l_mm: np.ndarray) -> None:
        self.data.append(
            np.concatenate(
                (units.theta_to_net(theta_rad), units.f_to_net(f_n), units.l_to_net(l_mm))
            )
        )

    def _rows(self) -> torch.Tensor:
        D, M, p = self.n.D, self.n.M, self.params
        n = len(self.data)
        pick = self.rng.choice(n - 1, size=min(p.n_data, n - 1), replace=False)
        rows = torch.tensor(np.asarray(self.data, dtype=np.float32)[np.r_[pick, n - 1]])
        if getattr(p, "zero_sample", True):
            rows = torch.cat((rows, torch.zeros(1, D + 2 * M)))
        if not self.r.all():
            rr = torch.tensor(self.r)
            f = rows[:, D : D + M] * rr
            out = self.n.mod.decode(self.n._enc("i", rows[:, :D], f, torch.zeros(len(rows), M)))
            l = rows[:, D + M :] * rr + out[:, D + M :].detach() * (1.0 - rr)
            rows = torch.cat((rows[:, :D], f, l), dim=1)
        return rows

    def update(self) -> float:
        D, M, p = self.n.D, self.n.M, self.params
        rows = self._rows()
        k = rows.shape[0]
        y = rows.repeat(3, 1)
        mask = torch.from_numpy(np.repeat(MASK_TABLE, k, axis=0))
        x = masked_inputs(y, mask, D, M)
        keep = torch.tensor(self.r)
        last = 0.0
        for _ in range(p.epochs):
            perm = torch.from_numpy(self.rng.permutation(y.shape[0]))
            total = 0.0
            for lo in range(0, y.shape[0], p.batch_size):
                idx = perm[lo : lo + p.batch_size]
                self.opt.zero_grad()
                loss = parts_loss(self.n.mod(x[idx]), y[idx], D, M, self.w, keep)
                loss.backward()  # type: ignore[no-untyped-call]
                self.opt.step()
                total += loss.item() * len(idx)
            last = total / y.shape[0]
        return last

    def flat_weights(self) -> np.ndarray:
        return self.n.mod.to_net().flat


class NaiveDetector:
    """Per-muscle mean and 2×2 covariance, inverted and applied muscle by muscle."""

    def __init__(self, naive: NaiveRmae, params: DetectParams) -> None:
        self.n, self.params = naive, params
        self.floor = torch.tensor(
            [
                (units.F_NET_PER_N * params.sigma_floor_f_n) ** 2,
                (units.L_NET_PER_MM * params.sigma_floor_l_mm) ** 2,
            ],
            dtype=torch.float64,
        )
        self.mu: list[torch.Tensor] = []
        self.inv: list[torch.Tensor] = []

    def _errors(self, f_n: np.ndarray, l_mm: np.ndarray) -> torch.Tensor:
        D, M = self.n.D, self.n.M
        f = torch.tensor(np.atleast_2d(f_n).astype(np.float32) * np.float32(units.F_NET_PER_N))
        l = torch.tensor(np.atleast_2d(l_mm).astype(np.float32) * np.float32(units.L_NET_PER_MM))
        out = self.n.mod.decode(self.n._enc("ii", torch.zeros(len(f), D), f, l))
        return torch.stack((f - out[:, D : D + M], l - out[:, D + M :]), dim=-1).double()

    def rebuild(self, f_n: np.ndarray, l_mm: np.ndarray) -> None:
        e = self._errors(f_n, l_mm)  # (N, M, 2)
        self.mu, self.inv = [], []
        for j in range(self.n.M):
            ej = e[:, j, :]
            self.mu.append(ej.mean(dim=0))
            self.inv.append(torch.linalg.inv(torch.cov(ej.T) + torch.diag(self.floor)))

    def distances(self, f_n: np.ndarray, l_mm: np.ndarray) -> np.ndarray:
        e = self._errors(f_n, l_mm)[0]
        d = []
        for j in range(self.n.M):
            c = e[j] - self.mu[j]
            d.append(torch.sqrt(torch.clamp(c @ self.inv[j] @ c, min=0.0)))
        return torch.stack(d).detach().numpy()
