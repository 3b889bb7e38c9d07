"""Anomaly detector: per-muscle Mahalanobis distance of the RMAE reconstruction error.

The model keeps the last N_detect_data online-learning samples. At every new sample it recomputes,
for each muscle j, e_j = (f_j, l_j) − (f_pred,j, l_pred,j) with (·)_pred = h_dec(h_enc,ii(f, l)),
and the mean μ_j and 2×2 covariance Σ_j of e_j over the samples (one pair per muscle, since the
muscles' errors have different sizes). Live frames give d_j = sqrt((e_j − μ_j)ᵀ Σ_j⁻¹ (e_j − μ_j));
d_j > C_detect_thre flags muscle j. Samples are taken at rest and often repeat, so Σ_j can be
nearly singular; it is regularised as Σ_j + diag(σ_f², σ_l²) with the floors of DetectParams
(0.5 N, 0.5 mm by default), i.e. an error smaller than the sensor resolution never counts as large.
Muscles already known ruptured (r_j = 0) are never flagged.

Gate (DetectParams.gate_frac, beyond the paper): a new sample whose d_j against the current
anomaly model exceeds gate_frac · C is kept out of it. The paper rebuilds at every sample, and a
sample of a broken robot that stayed under C inflates Σ so much that the rupture is never flagged
afterwards; kept out, the rupture stays visible until a posture pushes d_j over C. Intact samples
sit far below the gate (docs/system.md, "Measured behind the defaults").

Isolation (DetectParams.isolate, on by default; beyond the paper): with only a few muscles, one
corrupted muscle drags the h_enc,ii reconstruction of the others along, so several d_j exceed the
threshold together. When any
d_j > C, the z-update loop fits the state once per candidate j with muscle j left out (all
candidates in one batch); if leaving out j brings every other muscle under C, only j is flagged.
If no single muscle explains the alarm, every muscle over C stays flagged, as in the paper.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from rmae import units, validate
from rmae.errors import RmaeInputError
from rmae.infer import net_inputs
from rmae.model import RmaeModel
from rmae.params import DetectParams
from rmae.zsearch import NormTerm, search

_DETECTPARAMS = DetectParams()


def over_gate(d: object, r: object, c_thre: float, gate_frac: float | None) -> bool:
    """True when an intact muscle's d_j (r_j > 0) exceeds gate_frac · C: too anomalous a frame
    to learn from, for the anomaly model and (services/learner) for the network alike."""
    if gate_frac is None:
        return False
    return bool(((np.asarray(d) > gate_frac * c_thre) & (np.asarray(r) > 0)).any())


@dataclass
class Detection:
    d: np.ndarray  # (M,) Mahalanobis distances (0 while not ready)
    flagged: np.ndarray  # (M,) bool
    ready: bool

    @property
    def any(self) -> bool:
        return bool(self.flagged.any())


class AnomalyDetector:
    def __init__(
        self, model: RmaeModel, params: DetectParams = _DETECTPARAMS, r: object = None
    ) -> None:
        self.model, self.params = model, params
        self.r = validate.rupture(r, model.M)
        self._f: deque[np.ndarray] = deque(maxlen=params.n_data)
        self._l: deque[np.ndarray] = deque(maxlen=params.n_data)
        self.paused = False
        self._mu: np.ndarray | None = None  # (M, 2)
        self._inv: np.ndarray | None = None  # (3, M): Σ⁻¹ entries 00, 01, 11
        self._floor = (
            np.array(
                [
                    units.F_NET_PER_N * params.sigma_floor_f_n,
                    units.L_NET_PER_MM * params.sigma_floor_l_mm,
                ]
            )
            ** 2
        )

    @property
    def ready(self) -> bool:
        return self._mu is not None

    @property
    def n_samples(self) -> int:
        return len(self._f)

    def set_model(self, model: RmaeModel, rebuild: bool = True) -> None:
        self.model = model
        if rebuild:
            self.rebuild()

    def set_rupture(self, r: object) -> None:
        self.r = validate.rupture(r, self.model.M)

    def pause(self) -> None:
        self.paused = True

    def resume(self) -> None:
        self.paused = False

    def reset(self) -> None:
        """Drops every sample and the built model (rupture protocol)."""
        self._f.clear()
        self._l.clear()
        self._mu = self._inv = None

    def samples(self) -> tuple[np.ndarray, np.ndarray]:
        """The window's samples in physical units: (f [N] (n, M), l [mm] (n, M))."""
        M = self.model.M
        f = np.asarray(list(self._f), dtype=np.float64).reshape(-1, M)
        l = np.asarray(list(self._l), dtype=np.float64).reshape(-1, M)
        return units.f_from_net(f), units.l_from_net(l)

    def load_samples(self, f_n: object, l_mm: object) -> None:
        """Replace the window by these samples (a stored window, after a restart) and rebuild;
        at most the window's size, the latest kept."""
        f, l, _ = net_inputs(self.model, "ii", None, f_n, l_mm)
        self._f.clear()
        self._l.clear()
        self._f.extend(f)
        self._l.extend(l)
        self.rebuild()

    def add_sample(self, f_n: object, l_mm: object) -> bool:
        """Adds one online-learning sample and rebuilds; ignored while paused or gated out."""
        f, l, _ = net_inputs(self.model, "ii", None, f_n, l_mm)
        if self.paused or self.gated(f_n, l_mm):
            return False
        self._f.append(f[0])
        self._l.append(l[0])
        self.rebuild()
        return True

    def gated(self, f_n: object, l_mm: object) -> bool:
        """True when the frame is too anomalous to become part of the anomaly model."""
        p = self.params
        if p.gate_frac is None or self._mu is None:
            return False
        return over_gate(self.distances(f_n, l_mm), self.r, p.c_thre, p.gate_frac)

    def _errors(self, f: np.ndarray, l: np.ndarray) -> np.ndarray:
        """e (B, M, 2) of (f, l) against h_dec(h_enc,ii(f, l)), network units."""
        net = self.model.net
        out = net.decode(net.encode_parts("ii", f, l))
        D, M = net.D, net.M
        return np.stack((f - out[:, D : D + M], l - out[:, D + M :]), axis=-1)

    def rebuild(self) -> None:
        if len(self._f) < self.params.min_samples or len(self._f) < 2:
            self._mu = self._inv = None
            return
        e = self._errors(np.asarray(self._f), np.asarray(self._l)).astype(np.float64)
        mu = e.mean(axis=0)
        c = e - mu
        n = e.shape[0]
        s00 = (c[..., 0] ** 2).sum(0) / (n - 1) + self._floor[0]
        s11 = (c[..., 1] ** 2).sum(0) / (n - 1) + self._floor[1]
        s01 = (c[..., 0] * c[..., 1]).sum(0) / (n - 1)
        det = s00 * s11 - s01 * s01
        self._mu = mu
        self._inv = np.stack((s11 / det, -s01 / det, s00 / det))

    def distances(self, f_n: object, l_mm: object) -> np.ndarray:
        """d_j (M,) for one frame, or (B, M) for a batch; zeros while not ready."""
        f, l, single = net_inputs(self.model, "ii", None, f_n, l_mm)
        if self._mu is None:
            d = np.zeros(f.shape, dtype=np.float64)
        else:
            d = self._mahalanobis(self._errors(f, l))
        return d[0] if single else d

    def _mahalanobis(self, e: np.ndarray) -> np.ndarray:
        assert self._mu is not None and self._inv is not None
        e = e - self._mu
        e0, e1 = e[..., 0], e[..., 1]
        i00, i01, i11 = self._inv
        d: np.ndarray = np.sqrt(np.maximum(e0 * e0 * i00 + 2 * e0 * e1 * i01 + e1 * e1 * i11, 0))
        return d

    def isolate(self, f_n: object, l_mm: object) -> tuple[int | None, np.ndarray]:
        """The muscle whose exclusion explains the frame, and d of the others per candidate.

        Returns (j or None, D (M, M)) with D[j, k] the distance of muscle k when j is left out.
        """
        f, l, _ = net_inputs(self.model, "ii", None, f_n, l_mm)
        net, M = self.model.net, self.model.M
        D = net.D
        keep = (1.0 - np.eye(M, dtype=np.float32)) * self.r  # row j: all intact muscles but j
        ff, ll = np.repeat(f, M, axis=0), np.repeat(l, M, axis=0)
        terms = [
            NormTerm(D, D + M, 1.0, target=ff, mask=keep),
            NormTerm(D + M, D + 2 * M, 1.0, target=ll, mask=keep),
        ]
        res = search(net, net.encode_parts("ii", ff, ll), terms)
        e = np.stack((ff - res.out[:, D : D + M], ll - res.out[:, D + M :]), axis=-1)
        dd = self._mahalanobis(e)
        worst = np.where(keep > 0, dd, 0.0).max(axis=1)
        explains = (worst <= self.params.c_thre) & (self.r > 0)
        if not explains.any():
            return None, dd
        # several single exclusions can fit (1 DOF, 3 muscles leaves little redundancy): take the
        # one that needs the smallest error on the excluded muscle itself
        own = np.where(explains, np.diag(dd), np.inf)
        return int(own.argmin()), dd

    def check(self, f_n: object, l_mm: object) -> Detection:
        """Distances and flags for one frame (flags stay off while paused or not ready)."""
        d = np.asarray(self.distances(f_n, l_mm))
        if d.ndim != 1:
            raise RmaeInputError("check takes one frame; use distances() for batches")
        ok = self.ready and not self.paused
        flagged = (d > self.params.c_thre) & (self.r > 0) if ok else np.zeros(d.shape, bool)
        if self.params.isolate and flagged.sum() > 1:
            j, _ = self.isolate(f_n, l_mm)
            if j is not None:
                flagged = np.zeros(d.shape, bool)
                flagged[j] = True
        return Detection(d, flagged, self.ready)
