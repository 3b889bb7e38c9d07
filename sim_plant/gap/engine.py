"""The fitting engine behind the selection layer: replay measured commands through a twin with
candidate effects, whiten the residual by the noise σ, and fit with ``sim_plant.gap.fit``.

Each evaluation builds a fresh plant from the nominal description (effects that edit the
description need a new model, and no state may leak from one candidate to the next). Every
trajectory is replayed from a reset at its measured starting posture; its first rest
(``settle_frames``) is not scored, because the twin arrives there from its own settling.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from schemas.robot import RobotSpec
from sim_plant.effects import Effect, make_effect
from sim_plant.effects.thermal import TEMPERATURE
from sim_plant.gap import library as lib
from sim_plant.gap.data import Measured
from sim_plant.gap.fit import FreeParam, fit
from sim_plant.gap.select import Candidate, FitResult
from sim_plant.gap.stats import GapDataError
from sim_plant.plant import SimPlant

Params = dict[str, dict[str, float]]


def build_effects(cands: tuple[Candidate, ...], params: Params) -> list[Effect]:
    out = []
    for c in cands:
        kw: dict[str, float | int] = {**params[c.key], **c.where}
        if c.muscle is not None:
            kw["muscle"] = c.muscle
        out.append(make_effect(c.effect, **kw))
    return out


def replay(
    spec: RobotSpec, effects: list[Effect], m: Measured, trajs: list[int]
) -> dict[int, np.ndarray]:
    """Predicted frames (T_k, C) per trajectory: reset at its measured posture, then commands."""
    plant = SimPlant(spec, effects=effects)
    lo, hi = np.array(spec.joint_ranges_rad()).T
    warm = [x for x in effects if TEMPERATURE in x.inputs]
    if warm and m.temperature_c is None:
        raise GapDataError(f"effect {warm[0].name} needs the recording's temperature channel")
    out = {}
    for k in trajs:
        s, e = m.bounds()[k]
        plant.reset(theta_rad=np.clip(m.theta_rad[s], lo + 1e-3, hi - 1e-3))
        Y = np.empty((e - s, spec.D + 2 * spec.M))
        for j in range(s, e):
            for x in warm:
                x.set_input(TEMPERATURE, m.temperature_c[j])  # type: ignore[index]
            r = plant.read()
            Y[j - s] = np.concatenate([r.theta_rad, r.tension_n, r.length_mm])
            plant.set_length_command(m.l_ref_mm[j])
            plant.advance_period()
        out[k] = Y
    return out


@dataclass
class EngineConfig:
    settle_frames: int = 100
    max_iters: int = 6
    starts: int = 2
    budget_per_start: int = 24


class TwinEngine:
    """``Engine`` for ``sim_plant.gap.select.greedy`` on a MuJoCo twin."""

    def __init__(self, spec: RobotSpec, m: Measured, sigma: np.ndarray, train: list[int],
                 held: list[int], config: EngineConfig | None = None) -> None:  # fmt: skip
        self.spec, self.m, self.sigma = spec, m, sigma
        self.train, self.held = train, held
        self.cfg = config or EngineConfig()
        self.Y = m.values()
        self.evaluations = 0
        self.log: list[tuple[str, int, float]] = []  # (what, evaluations, seconds)
        self._estimates: dict[str, dict[str, float]] = {}
        self._r_cache: dict[tuple, np.ndarray] = {}

    # -- residuals ------------------------------------------------------------------------
    def scored(self, k: int) -> slice:
        s, e = self.m.bounds()[k]
        return slice(s + min(self.cfg.settle_frames, (e - s) // 2), e)

    def whitened(self, pred: dict[int, np.ndarray], k: int) -> np.ndarray:
        s, _ = self.m.bounds()[k]
        sl = self.scored(k)
        return (pred[k][sl.start - s :] - self.Y[sl]) / self.sigma

    def predict(self, cands: tuple[Candidate, ...], params: Params, trajs: list[int]) -> dict:
        self.evaluations += 1
        return replay(self.spec, build_effects(cands, params), self.m, trajs)

    def train_residual(self, cands: tuple[Candidate, ...], params: Params) -> np.ndarray:
        key = (cands, tuple(sorted((k, tuple(sorted(v.items()))) for k, v in params.items())))
        if key not in self._r_cache:
            pred = self.predict(cands, params, self.train)
            self._r_cache[key] = np.concatenate(
                [self.whitened(pred, k).ravel() for k in self.train]
            )
        return self._r_cache[key]

    def held_chi2n(self, cands: tuple[Candidate, ...], params: Params) -> float:
        pred = self.predict(cands, params, self.held)
        z = np.vstack([self.whitened(pred, k) for k in self.held])
        return float(np.mean(np.mean(z * z, axis=0)))

    # -- Engine protocol ------------------------------------------------------------------
    def baseline(self) -> FitResult:
        r = self.train_residual((), {})
        return FitResult((), {}, {}, float(r @ r), r.size, self.held_chi2n((), {}))

    def screen(self, current: FitResult, cand: Candidate) -> float:
        """Secant Gauss-Newton step from the current model towards the candidate's probe value."""
        r0 = self.train_residual(current.candidates, current.params)
        nominal, probe = lib.nominal(cand), lib.probe(cand)
        free = lib.free_params(cand)
        cols = []
        for p in free:
            vals = {**nominal, p.name: probe[p.name]}
            r1 = self.train_residual(
                (*current.candidates, cand), {**current.params, cand.key: vals}
            )
            cols.append((r1 - r0) / (probe[p.name] - nominal[p.name]))
        J = np.stack(cols, axis=1)
        lo = np.array([p.lo - nm for p, nm in zip(free, nominal.values(), strict=True)])
        hi = np.array([p.hi - nm for p, nm in zip(free, nominal.values(), strict=True)])
        step = lsq_linear(J, -r0, bounds=(lo, hi)).x
        self._estimates[cand.key] = {
            p.name: float(nominal[p.name] + s) for p, s in zip(free, step, strict=True)
        }
        r = r0 + J @ step
        return float(r @ r)

    def _starts(self, cand: Candidate, free: list[FreeParam]) -> list[np.ndarray]:
        """Screening estimate, probe value, then further out: the cost surface is not convex."""
        probe = lib.probe(cand)
        guesses = []
        for g in range(self.cfg.starts):
            x = []
            for p in free:
                if g == 0 and cand.key in self._estimates:
                    x.append(self._estimates[cand.key][p.name])
                else:
                    far = p.nominal + (probe[p.name] - p.nominal) * (0.5 + g)
                    x.append(probe[p.name] if g == 1 else far)
            guesses.append(np.array(x))
        return guesses

    def fit(self, cands: tuple[Candidate, ...], warm: FitResult | None) -> FitResult:
        n0, t0 = self.evaluations, time.perf_counter()
        out = self._fit(cands, warm)
        label = "+".join(c.key for c in cands)
        self.log.append((label, self.evaluations - n0, time.perf_counter() - t0))
        return out

    def _fit(self, cands: tuple[Candidate, ...], warm: FitResult | None) -> FitResult:
        """Multi-start on the new candidate with the accepted effects held, then a joint refit
        of everything from the best start (single-effect estimates absorb the others)."""
        free = [p for c in cands for p in lib.free_params(c)]
        base = warm.params if warm else {}
        new = cands[-1]
        new_free = lib.free_params(new)

        def unpack(x: np.ndarray, which: list[FreeParam]) -> Params:
            out: Params = {k: dict(v) for k, v in base.items() if k != new.key}
            for p, v in zip(which, x, strict=True):
                out.setdefault(p.key, {})[p.name] = float(v)
            return out

        kw = {"max_iters": self.cfg.max_iters, "budget_per_start": self.cfg.budget_per_start}
        stage = fit(new_free, lambda x: self.train_residual(cands, unpack(x, new_free)),
                    self._starts(new, new_free), **kw)  # fmt: skip
        res = stage
        if len(free) > len(new_free):
            x0 = np.array([base[p.key][p.name] if p.key in base else 0.0 for p in free])
            x0[-len(new_free) :] = stage.values
            res = fit(free, lambda x: self.train_residual(cands, unpack(x, free)), [x0], **kw)
        params = unpack(res.values, free)
        ci: Params = {}
        insignificant = []
        for p, v, w in zip(free, res.values, res.ci, strict=True):
            ci.setdefault(p.key, {})[p.name] = float(w)
            if abs(v - p.nominal) <= w:
                insignificant.append(p.label)
        return FitResult(cands, params, ci, res.cost, res.n_res, self.held_chi2n(cands, params),
                         res.at_bound, insignificant)  # fmt: skip
