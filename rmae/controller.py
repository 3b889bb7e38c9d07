"""The RMAE controller: search z for the least-tension posture that holds θ_ref, output l_ref.

z = h_enc,i(θ_ref, f_cur); the z-update loop (rmae.zsearch) on
L_control = w1‖f‖ + w2‖θ − θ_ref‖ + w3‖τ_ref + Gᵀ(θ_ref, f_cur) f‖ (+ w4‖f_i‖ for ruptured i);
then l_ref = l_pred + l_comp(f_pred) with l_comp(f) = −(f − f_bias)/K_stiff.
All norms are plain L2 norms; θ and f in network units, the torque term in N·mm (see rmae.units
for why). τ_ref [N·m] is the joint torque the muscles must produce: at equilibrium
τ_ref = −Gᵀf with G = ∂l/∂θ (a tension shortening the muscle turns the joint the other way).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmae import units, validate
from rmae.errors import RmaeInputError
from rmae.infer import jacobian_net, net_inputs
from rmae.model import RmaeModel
from rmae.params import ControlParams
from rmae.zsearch import NormTerm, search

_CONTROLPARAMS = ControlParams()


@dataclass
class ControlResult:
    l_ref_mm: np.ndarray
    theta_pred_rad: np.ndarray
    f_pred_n: np.ndarray
    l_pred_mm: np.ndarray
    loss: np.ndarray
    loss_start: np.ndarray


class Controller:
    """Stateless apart from its model, rupture vector and the low-level stiffness constants."""

    def __init__(
        self,
        model: RmaeModel,
        k_stiff_n_per_mm: float,
        f_bias_n: float,
        params: ControlParams = _CONTROLPARAMS,
        r: object = None,
    ) -> None:
        self.k_stiff_n_per_mm = validate.positive("k_stiff_n_per_mm", k_stiff_n_per_mm)
        self.f_bias_n = validate.non_negative("f_bias_n", f_bias_n)
        self.params = params
        self.model = model
        self.r = validate.rupture(r, model.M)

    @classmethod
    def from_spec(cls, model: RmaeModel, spec: object, **kw: object) -> Controller:
        c = spec.control  # type: ignore[attr-defined]
        return cls(model, c.k_stiff_n_per_mm, c.f_bias_n, **kw)  # type: ignore[arg-type]

    def set_model(self, model: RmaeModel) -> None:
        if (model.D, model.M) != (self.model.D, self.model.M):
            raise RmaeInputError("set_model: D or M differ from the current model")
        self.model = model

    def set_rupture(self, r: object) -> None:
        self.r = validate.rupture(r, self.model.M)

    def _f_floor(self, P: int, r: np.ndarray) -> np.ndarray | None:
        """Target of the tension term: 0 (the paper) or f_bias, the lowest tension the
        stiffness control holds (f_send = f_bias + max(0, ·) never goes below it); a ruptured
        muscle holds nothing, so its floor is 0 either way."""
        if self.params.tension_floor == "zero":
            return None
        floor = np.float32(self.f_bias_n * units.F_NET_PER_N) * r.astype(np.float32)
        return np.broadcast_to(floor, (P, self.model.M)).copy()

    def terms(
        self, theta_ref: np.ndarray, f_cur: np.ndarray, tau_ref: np.ndarray, r: np.ndarray
    ) -> list[NormTerm]:
        """The loss L'_control for P problems, all in network units."""
        net, p = self.model.net, self.params
        D, M = net.D, net.M
        G = jacobian_net(net, theta_ref, f_cur, p.dtheta_rad)  # (P, M, D)
        fs = (D, D + M)
        terms = [
            NormTerm(*fs, p.w1, target=self._f_floor(f_cur.shape[0], r)),
            NormTerm(0, D, p.w2, target=theta_ref),
            NormTerm(*fs, p.w3, target=-tau_ref, mat=G * np.float32(units.GTF_LOSS_PER_NET)),
            NormTerm(*fs, p.w4, mask=(1.0 - r).astype(np.float32)),
        ]
        if p.tension_bound == "bias":
            bias = np.full((f_cur.shape[0], M), self.f_bias_n * units.F_NET_PER_N, np.float32)
            mask = r.astype(np.float32)
            terms.append(NormTerm(*fs, p.w_bound, target=bias, mask=mask, below_only=True))
        return terms

    def solve(
        self, theta_ref_rad: object, f_cur_n: object, tau_ref_nm: object, r: object = None
    ) -> ControlResult:
        """l_ref [mm] for θ_ref; one problem (vectors) or a batch ((P, ·) arrays)."""
        rr = self.r if r is None else validate.rupture(r, self.model.M)
        th, f, single = net_inputs(self.model, "i", theta_ref_rad, f_cur_n, None)
        tau, _ = validate.batch("tau_ref_nm", tau_ref_nm, self.model.D)
        validate.same_rows(theta_ref_rad=th, tau_ref_nm=tau)
        net = self.model.net
        z0 = net.encode_parts("i", th, f)
        tau_loss = (tau * units.TORQUE_LOSS_PER_NM).astype(np.float32)
        res = search(net, z0, self.terms(th, f, tau_loss, rr), self.params.search)
        th_p, f_p, l_p = units.state_from_net(*net.split(res.out))
        l_ref = l_p - (f_p - self.f_bias_n) / self.k_stiff_n_per_mm
        out = ControlResult(
            l_ref, th_p, f_p, l_p, res.loss.astype(np.float64), res.loss_start.astype(np.float64)
        )
        if single:
            out = ControlResult(*(np.asarray(v)[0] for v in vars(out).values()))
        return out
