"""Joint-angle estimation from muscle tensions and lengths: plain, method A and method A'.

- plain:  θ_est = h_dec,θ(h_enc,ii(f_cur, l_cur)).
- A:      for ruptured i, f_i = 0 and l_i = h_dec,l(h_enc,i(θ_est,prev, f_cur))_i, then plain.
- A':     z = h_enc,ii(f_cur, l_cur), then the z-update loop on
          L_estimate = w5‖f_i‖ + w6‖r⊗(f − f_cur)‖ + w7‖r⊗(l − l_cur)‖; θ_est = h_dec,θ(z).
          With ``EstimateParams.a_prime_start="substituted"`` the search starts from method A's
          substituted inputs instead (same loss, a start away from a cut wire's reading).
The functions take batches; ``Estimator`` keeps θ_est,prev between frames for method A.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from rmae import units, validate
from rmae.errors import RmaeInputError
from rmae.infer import net_inputs
from rmae.model import RmaeModel
from rmae.params import EstimateParams
from rmae.zsearch import NormTerm, search

_ESTIMATEPARAMS = EstimateParams()

Method = Literal["plain", "A", "A_prime"]
METHODS: tuple[str, ...] = ("plain", "A", "A_prime")


def _theta_out(model: RmaeModel, theta_net: np.ndarray, single: bool) -> np.ndarray:
    th = units.theta_from_net(theta_net)
    return th[0] if single else th


def estimate_plain(model: RmaeModel, f_cur_n: object, l_cur_mm: object) -> np.ndarray:
    f, l, single = net_inputs(model, "ii", None, f_cur_n, l_cur_mm)
    net = model.net
    return _theta_out(model, net.decode(net.encode_parts("ii", f, l))[:, : net.D], single)


def estimate_a(
    model: RmaeModel, f_cur_n: object, l_cur_mm: object, r: object, theta_prev_rad: object
) -> np.ndarray:
    rr = validate.rupture(r, model.M)
    f, l, single = net_inputs(model, "ii", None, f_cur_n, l_cur_mm)
    prev, _ = validate.batch("theta_prev_rad", theta_prev_rad, model.D)
    validate.same_rows(f_cur_n=f, theta_prev_rad=prev)
    net = model.net
    f, l = _substituted(model, f, l, rr, prev)
    return _theta_out(model, net.decode(net.encode_parts("ii", f, l))[:, : net.D], single)


def _substituted(
    model: RmaeModel, f: np.ndarray, l: np.ndarray, rr: np.ndarray, prev_rad: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Network-unit (f, l) with each ruptured muscle's f set to 0 and its l predicted from
    θ_prev and the other tensions (method A's substitution)."""
    net = model.net
    if rr.all():
        return f, l  # nothing ruptured: nothing to substitute
    f = f * rr
    l_pred = net.decode(net.encode_parts("i", units.theta_to_net(prev_rad), f))[:, net.D + net.M :]
    return f, l * rr + l_pred * (1.0 - rr)


def estimate_a_prime(
    model: RmaeModel,
    f_cur_n: object,
    l_cur_mm: object,
    r: object,
    params: EstimateParams = _ESTIMATEPARAMS,
    theta_prev_rad: object = None,
) -> np.ndarray:
    """``theta_prev_rad`` is used only by the "substituted" start (ignored without a rupture)."""
    rr = validate.rupture(r, model.M)
    f, l, single = net_inputs(model, "ii", None, f_cur_n, l_cur_mm)
    net = model.net
    D, M = net.D, net.M
    terms = [
        NormTerm(D, D + M, params.w5, mask=(1.0 - rr).astype(np.float32)),
        NormTerm(D, D + M, params.w6, target=f, mask=rr),
        NormTerm(D + M, D + 2 * M, params.w7, target=l, mask=rr),
    ]
    f0, l0 = f, l
    if params.a_prime_start == "substituted" and theta_prev_rad is not None and not rr.all():
        prev, _ = validate.batch("theta_prev_rad", theta_prev_rad, model.D)
        validate.same_rows(f_cur_n=f, theta_prev_rad=prev)
        f0, l0 = _substituted(model, f, l, rr, prev)
    res = search(net, net.encode_parts("ii", f0, l0), terms, params.search)
    return _theta_out(model, res.out[:, :D], single)


class Estimator:
    """Stateful per-frame estimator (keeps θ_est,prev for method A and A's substituted start)."""

    def __init__(
        self,
        model: RmaeModel,
        method: Method = "plain",
        r: object = None,
        params: EstimateParams = _ESTIMATEPARAMS,
    ) -> None:
        if method not in METHODS:
            raise RmaeInputError(f"method must be one of {METHODS}, got {method!r}")
        self.model, self.method, self.params = model, method, params
        self.r = validate.rupture(r, model.M)
        self.theta_prev_rad: np.ndarray | None = None
        self._a_prime_t_s: float | None = None  # plant time of the last A' answer

    def set_model(self, model: RmaeModel) -> None:
        if (model.D, model.M) != (self.model.D, self.model.M):
            raise RmaeInputError("set_model: D or M differ from the current model")
        self.model = model
        self._a_prime_t_s = None  # the new model's first frame gets A'

    def set_rupture(self, r: object) -> None:
        self.r = validate.rupture(r, self.model.M)

    def reset(self) -> None:
        self.theta_prev_rad = None
        self._a_prime_t_s = None

    def _a_prime_due(self, t_s: float | None) -> bool:
        """Whether this frame gets A' (else method A from the last estimate, which is the plain
        estimate while nothing is ruptured). With a muscle ruptured every frame gets A': method
        A between A' frames leans on its own previous estimate (docs/system.md)."""
        last, period = self._a_prime_t_s, self.params.a_prime_period_s
        if period <= 0.0 or t_s is None or last is None or self.theta_prev_rad is None:
            return True
        if not self.r.all():
            return True
        return not 0.0 <= t_s - last < period  # a period passed, or time went backwards

    def estimate(self, f_cur_n: object, l_cur_mm: object, t_s: float | None = None) -> np.ndarray:
        """θ_est [rad] (D,) for one frame at plant time ``t_s`` [s] (used by A''s period)."""
        if self.method == "plain":
            th = estimate_plain(self.model, f_cur_n, l_cur_mm)
        elif self.method == "A_prime" and not self._a_prime_due(t_s):
            th = estimate_a(self.model, f_cur_n, l_cur_mm, self.r, self.theta_prev_rad)
        elif self.method == "A_prime":
            th = estimate_a_prime(
                self.model, f_cur_n, l_cur_mm, self.r, self.params, self.theta_prev_rad
            )
            self._a_prime_t_s = t_s
        else:
            if self.theta_prev_rad is None:
                # first frame: no previous estimate yet, start from the A' answer
                self.theta_prev_rad = np.atleast_1d(
                    estimate_a_prime(self.model, f_cur_n, l_cur_mm, self.r, self.params)
                )
            th = estimate_a(self.model, f_cur_n, l_cur_mm, self.r, self.theta_prev_rad)
        th = np.asarray(th)
        if th.ndim != 1:
            raise RmaeInputError(
                "Estimator.estimate takes one frame; use the functions for batches"
            )
        self.theta_prev_rad = th
        return th
