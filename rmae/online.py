"""Online learning of RMAE from the robot's own sensor frames (fast numpy path, analytic grads).

A frame becomes a training sample when the robot is stationary (θ and l steady over the last
``still_frames`` frames) and θ or f moved farther than a threshold from the previous sample. Once
more than N_thre samples are held, every new sample triggers one update: N_data random earlier
samples + the latest + one anchor row, each with all three masks, 3 × (N_data + 2) rows,
N_epoch epochs of minibatches of N_batch rows (N_online_batch read as the minibatch size, as for
the initial training), Adam, loss L_online = L_initial. With rupture r: f_i = 0, l_i replaced by
h_dec,l(h_enc,i(θ, f))_i and the l_i term dropped (L'_online); the anchor row gets the same.
The anchor row (OnlineParams.anchor) is the paper's (0, 0, 0) by default, the robot's own
calibration state (θ_cal, f = 0, l_cal) on request, or left out.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from rmae import units, validate
from rmae.errors import RmaeInputError
from rmae.model import RmaeModel
from rmae.net import F32, MASK_TABLE, Adam
from rmae.params import OnlineParams

_ONLINEPARAMS = OnlineParams()


@dataclass
class ObserveResult:
    taken: bool = False
    updated: bool = False
    loss: float | None = None


class OnlineLearner:
    """Owns the sample store and updates ``model`` in place (``model.version`` counts updates)."""

    def __init__(
        self,
        model: RmaeModel,
        params: OnlineParams = _ONLINEPARAMS,
        r: object = None,
        seed: int = 0,
    ) -> None:
        self.model, self.params = model, params
        self.r = validate.rupture(r, model.M)
        self.rng = np.random.default_rng(seed)
        self.adam = Adam(model.net.flat.size, lr=params.lr)
        self._grad = np.empty(model.net.flat.size, dtype=F32)
        self.paused = False
        self._data: list[np.ndarray] = []  # rows (θ, f, l) in network units
        self._last: np.ndarray | None = None  # the latest candidate, stored or not yet
        self._window: deque[np.ndarray] = deque(maxlen=params.still_frames)
        self._w = np.array([params.weights.w_theta, params.weights.w_f, params.weights.w_l], F32)
        self._anchor = self._anchor_row(params)

    # ----------------------------------------------------------------- state
    @property
    def n_samples(self) -> int:
        return len(self._data)

    def samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The accumulated samples in physical units (θ [rad], f [N], l [mm])."""
        D, M = self.model.D, self.model.M
        a = np.asarray(self._data, dtype=F32).reshape(-1, D + 2 * M)
        return units.state_from_net(a[:, :D], a[:, D : D + M], a[:, D + M :])

    def set_rupture(self, r: object) -> None:
        self.r = validate.rupture(r, self.model.M)

    def set_model(self, model: RmaeModel) -> None:
        """Switch to another model (e.g. a restored snapshot); the optimiser starts afresh."""
        if (model.D, model.M) != (self.model.D, self.model.M):
            raise RmaeInputError("set_model: D or M differ from the current model")
        self.model = model
        self.adam = Adam(model.net.flat.size, lr=self.params.lr)

    def reset(self) -> None:
        """Drops every accumulated sample (rupture protocol); the model is kept."""
        self._data.clear()
        self._window.clear()
        self._last = None

    def pause(self) -> None:
        self.paused = True

    def resume(self) -> None:
        self.paused = False

    # ----------------------------------------------------------------- frames
    def observe(self, theta_rad: object, f_n: object, l_mm: object) -> ObserveResult:
        """Feed one sensor frame; takes a sample and updates when the rule says so."""
        row = self.select(theta_rad, f_n, l_mm)
        return ObserveResult() if row is None else self._take(row)

    def select(self, theta_rad: object, f_n: object, l_mm: object) -> np.ndarray | None:
        """Feed one sensor frame; the sample row the rule picks from it, not yet stored.

        ``commit`` stores it, e.g. once the frame was checked for anomalies. The next candidate
        must be far enough from this one whether it was committed or not.
        """
        row = self._row(theta_rad, f_n, l_mm)
        self._window.append(row)
        if self.paused or not self._stationary() or not self._far(row):
            return None
        self._last = row
        return row

    def commit(self, row: np.ndarray) -> ObserveResult:
        """Store a row ``select`` picked, and update as usual (nothing while paused)."""
        if self.paused:
            return ObserveResult()
        return self._take(row)

    def add_sample(self, theta_rad: object, f_n: object, l_mm: object) -> ObserveResult:
        """Add a sample bypassing the stationary/distance rule (then update as usual)."""
        row = self._row(theta_rad, f_n, l_mm)
        if self.paused:
            return ObserveResult()
        self._last = row
        return self._take(row)

    def extend_store(
        self, theta_rad: object, f_n: object, l_mm: object, older: bool = False
    ) -> int:
        """Append stored samples (rows of θ [rad], f [N], l [mm], e.g. ``samples()`` of an earlier
        learner) without an update: a store carried over, as a learner that never heard of a
        rupture would keep it; ``older`` puts them before the samples held (a kept store that
        arrives after a restarted learner took new ones), so that the store stays in the order
        taken and the size limit drops the oldest. Returns the number of samples now held."""
        D, M = self.model.D, self.model.M
        th, _ = validate.batch("extend_store: theta_rad", theta_rad, D)
        f, _ = validate.batch("extend_store: f_n", f_n, M)
        l, _ = validate.batch("extend_store: l_mm", l_mm, M)
        if not th.shape[0] == f.shape[0] == l.shape[0]:
            raise RmaeInputError("extend_store: theta_rad, f_n and l_mm differ in length")
        rows = np.concatenate((units.theta_to_net(th), units.f_to_net(f), units.l_to_net(l)), 1)
        if older:
            self._data[:0] = list(rows)
        else:
            self._data.extend(rows)
        del self._data[: max(0, len(self._data) - self.params.max_samples)]
        self._last = None
        return len(self._data)

    def _row(self, theta_rad: object, f_n: object, l_mm: object) -> np.ndarray:
        D, M = self.model.D, self.model.M
        th = units.theta_to_net(validate.vector("theta_rad", theta_rad, D))
        f = units.f_to_net(validate.vector("f_n", f_n, M))
        l = units.l_to_net(validate.vector("l_mm", l_mm, M))
        return np.concatenate((th, f, l))

    def _anchor_row(self, p: OnlineParams) -> np.ndarray | None:
        """The extra row of every update in network units, or None."""
        D, M = self.model.D, self.model.M
        kind = p.anchor_kind
        if kind == "none":
            return None
        if kind == "zero":
            return np.zeros((1, D + 2 * M), F32)
        th = validate.vector("anchor_theta_rad", p.anchor_theta_rad, D)
        l = validate.vector("anchor_l_mm", p.anchor_l_mm, M)
        row = np.concatenate((units.theta_to_net(th), np.zeros(M), units.l_to_net(l)))
        return row.astype(F32)[None, :]

    @property
    def anchor_row(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The anchor row in physical units (θ [rad], f [N], l [mm]), None when left out."""
        if self._anchor is None:
            return None
        D, M = self.model.D, self.model.M
        a = self._anchor[0].astype(np.float64)
        th, f, l = units.state_from_net(a[:D], a[D : D + M], a[D + M :])
        return np.asarray(th), np.asarray(f), np.asarray(l)

    def _stationary(self) -> bool:
        p, D, M = self.params, self.model.D, self.model.M
        if len(self._window) < p.still_frames:
            return False
        w = np.asarray(self._window)
        dth = np.ptp(w[:, :D], axis=0).max() / units.THETA_NET_PER_RAD
        dl = np.ptp(w[:, D + M :], axis=0).max() / units.L_NET_PER_MM
        return bool(dth < p.still_theta_rad and dl < p.still_l_mm)

    def _far(self, row: np.ndarray) -> bool:
        last = self._last if self._last is not None else (self._data[-1] if self._data else None)
        if last is None:
            return True
        p, D, M = self.params, self.model.D, self.model.M
        dth = np.abs(row[:D] - last[:D]).max() / units.THETA_NET_PER_RAD
        df = np.abs(row[D : D + M] - last[D : D + M]).max() / units.F_NET_PER_N
        return bool(dth > p.theta_thre_rad or df > p.f_thre_n)

    def _take(self, row: np.ndarray) -> ObserveResult:
        self._data.append(row)
        if len(self._data) > self.params.max_samples:
            del self._data[0]
        if len(self._data) <= self.params.n_thre:
            return ObserveResult(taken=True)
        return ObserveResult(taken=True, updated=True, loss=self.update())

    # ----------------------------------------------------------------- the update
    def batch_rows(self) -> np.ndarray:
        """The N_data random + latest + anchor rows, with L'_online's substitution applied."""
        p, net = self.params, self.model.net
        D, M = net.D, net.M
        n = len(self._data)
        pick = self.rng.choice(n - 1, size=min(p.n_data, n - 1), replace=False)
        data = np.asarray(self._data, dtype=F32)
        parts = [data[pick], data[-1:]]
        if self._anchor is not None:
            parts.append(self._anchor.copy())
        rows = np.concatenate(parts)
        if not self.r.all():
            rows[:, D : D + M] *= self.r
            out = net.decode(net.encode_parts("i", rows[:, :D], rows[:, D : D + M]))
            broken = self.r == 0
            rows[:, D + M :][:, broken] = out[:, D + M :][:, broken]
        return rows

    def update(self) -> float:
        """One online update on fresh rows; returns the mean loss of its last epoch."""
        p, net = self.params, self.model.net
        D, M = net.D, net.M
        rows = self.batch_rows()
        k = rows.shape[0]
        y = np.tile(rows, (3, 1))
        mask = np.repeat(MASK_TABLE, k, axis=0)
        x = net.make_input(y[:, :D], y[:, D : D + M], y[:, D + M :], mask)
        last = 0.0
        for _ in range(p.epochs):
            perm = self.rng.permutation(y.shape[0])
            xp, yp = x[perm], y[perm]  # one gather per epoch; the minibatches are then views
            total = 0.0
            for lo in range(0, y.shape[0], p.batch_size):
                xb, yb = xp[lo : lo + p.batch_size], yp[lo : lo + p.batch_size]
                loss, grad = net.loss_and_grad(xb, yb, self._w, self.r, self._grad)
                self.adam.step(net.flat, grad)
                total += loss * yb.shape[0]
            last = total / y.shape[0]
        net.changed()
        self.model.version += 1
        self.model.r = self.r.copy()
        return last
