"""The fitting engine behind the selection layer: replay measured commands through a twin with
candidate effects, whiten the residual by the noise σ, and fit with ``sim_plant.gap.fit``.

Each evaluation builds a fresh plant from the nominal description (effects that edit the
description need a new model, and no state may leak from one candidate to the next). Every
trajectory is replayed from a reset at its measured starting posture; its first rest
(``settle_frames``) is not scored, because the twin arrives there from its own settling.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from schemas.robot import RobotSpec
from sim_plant.effects import Effect, make_effect
from sim_plant.effects.thermal import TEMPERATURE
from sim_plant.gap import library as lib
from sim_plant.gap import screen as sc
from sim_plant.gap.data import Measured
from sim_plant.gap.fit import FitOutput, FreeParam, fit
from sim_plant.gap.select import Candidate, FitResult, Screened
from sim_plant.gap.stats import GapDataError
from sim_plant.plant import SimPlant

Params = dict[str, dict[str, float]]
Array = np.ndarray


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
    screen_trajectories: int | None = 1  # training trajectories the screen replays (None: all)
    # a start whose training χ²/N ends at or below this (the noise) ends the multi-start
    # (``fit.fit``): a second start costs a whole fit
    enough_chi2n: float | None = 1.05
    # a screened step that goes past its probe is checked by one replay there (``screen``)
    check_extrapolation: bool = True
    # no joint refit after a new candidate's own fit left it at nominal (``TwinEngine._fit``)
    skip_idle_refit: bool = True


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
        self._r_cache: dict[tuple[Any, ...], np.ndarray] = {}
        self._pred_cache: dict[tuple[Any, ...], dict[int, np.ndarray]] = {}
        self._base: tuple[tuple[Any, ...], sc.Base] | None = None

    # -- residuals ------------------------------------------------------------------------
    def scored(self, k: int) -> slice:
        s, e = self.m.bounds()[k]
        return slice(s + min(self.cfg.settle_frames, (e - s) // 2), e)

    def whitened(self, pred: dict[int, np.ndarray], k: int) -> np.ndarray:
        s, _ = self.m.bounds()[k]
        sl = self.scored(k)
        return np.asarray((pred[k][sl.start - s :] - self.Y[sl]) / self.sigma, dtype=float)

    def predict(
        self, cands: tuple[Candidate, ...], params: Params, trajs: list[int]
    ) -> dict[int, np.ndarray]:
        self.evaluations += 1
        return replay(self.spec, build_effects(cands, params), self.m, trajs)

    def _params_key(self, cands: tuple[Candidate, ...], params: Params) -> tuple[Any, ...]:
        return (cands, tuple(sorted((k, tuple(sorted(v.items()))) for k, v in params.items())))

    def _predicted(
        self, cands: tuple[Candidate, ...], params: Params, trajs: list[int]
    ) -> dict[int, np.ndarray]:
        key = (self._params_key(cands, params), tuple(trajs))
        if key not in self._pred_cache:
            self._pred_cache[key] = self.predict(cands, params, trajs)
        return self._pred_cache[key]

    def residual(self, cands: tuple[Candidate, ...], params: Params, trajs: list[int]) -> Array:
        """Whitened residual of ``trajs``' scored frames, flattened (replays cached)."""
        key = (self._params_key(cands, params), tuple(trajs))
        if key not in self._r_cache:
            # predictions are kept only for the models screened from (``_predicted``)
            pred = self._pred_cache.get(key) or self.predict(cands, params, trajs)
            self._r_cache[key] = np.concatenate([self.whitened(pred, k).ravel() for k in trajs])
        return self._r_cache[key]

    def train_residual(self, cands: tuple[Candidate, ...], params: Params) -> np.ndarray:
        return self.residual(cands, params, self.train)

    def held_chi2n(self, cands: tuple[Candidate, ...], params: Params) -> float:
        pred = self.predict(cands, params, self.held)
        z = np.vstack([self.whitened(pred, k) for k in self.held])
        return float(np.mean(np.mean(z * z, axis=0)))

    # -- Engine protocol ------------------------------------------------------------------
    def baseline(self) -> FitResult:
        r = self.train_residual((), {})
        return FitResult((), {}, {}, float(r @ r), r.size, self.held_chi2n((), {}))

    @property
    def screen_trajs(self) -> list[int]:
        """Training trajectories the screen replays: ``screen_trajectories`` of them, spread."""
        n = self.cfg.screen_trajectories
        if n is None or n >= len(self.train):
            return list(self.train)
        return list(self.train[:: len(self.train) // n][:n])

    def _screen_base(self, current: FitResult) -> sc.Base:
        key = self._params_key(current.candidates, current.params)
        if self._base is None or self._base[0] != key:
            self._base = (key, self._make_base(current))
        return self._base[1]

    def _make_base(self, current: FitResult) -> sc.Base:
        trajs = self.screen_trajs
        pred = self._predicted(current.candidates, current.params, trajs)
        rows, rates = [], []
        for k in trajs:
            s, _ = self.m.bounds()[k]
            sl = self.scored(k)
            rows.append(pred[k][sl.start - s :])
            rates.append(np.gradient(pred[k], self.m.period_s, axis=0)[sl.start - s :])
        r0 = self.residual(current.candidates, current.params, trajs)
        return sc.Base(r0, np.vstack(rows), np.vstack(rates), self.sigma, self.spec.D, self.spec.M)

    def screen_chi2(self, model: FitResult) -> float:
        r = self.residual(model.candidates, model.params, self.screen_trajs)
        return float(r @ r)

    def screen(self, current: FitResult, cand: Candidate) -> Screened:
        """One-step linearised fit of ``cand`` added to the current model (``screen`` module)."""
        base = self._screen_base(current)
        n0 = self.evaluations
        if cand.effect in sc.SENSOR_ONLY:
            i = None if cand.muscle is None else self.spec.muscle_index(cand.muscle)
            J = sc.sensor_columns(base, cand, i)
            chi2, est = sc.linear_step(cand, base.r0, J)
        else:
            cands = (*current.candidates, cand)
            trajs = self.screen_trajs

            def res(vals: dict[str, float]) -> np.ndarray:
                return self.residual(cands, {**current.params, cand.key: vals}, trajs)

            J = sc.secant_columns(cand, base.r0, res)
            chi2, est = sc.linear_step(cand, base.r0, J)
            step = sc.credible(cand, est)
            if self.cfg.check_extrapolation and sc.extrapolates(cand, step):
                # a step past the probe leans on the secant far from where it was taken (a point
                # moved three probes' worth): one replay at the step (where the fit would start)
                # says what it gives, and the better one ranks
                r = res(step)
                chi2 = min(chi2, float(r @ r))
        self._estimates[cand.key] = est
        return Screened(chi2, est, self.evaluations - n0)

    def _starts(self, cand: Candidate, free: list[FreeParam]) -> list[np.ndarray]:
        """Screening estimate, probe value, then further out: the cost surface is not convex."""
        probe = lib.probe(cand)
        guesses = []
        est = sc.credible(cand, self._estimates[cand.key]) if cand.key in self._estimates else None
        for g in range(self.cfg.starts):
            x = []
            for p in free:
                if g == 0 and est is not None:
                    x.append(est[p.name])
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
                # the optimiser's finite-difference steps may cross a bound by round-off
                out.setdefault(p.key, {})[p.name] = float(np.clip(v, p.lo, p.hi))
            return out

        fit_from = functools.partial(fit, max_iters=self.cfg.max_iters,
                                     budget_per_start=self.cfg.budget_per_start,
                                     enough_chi2n=self.cfg.enough_chi2n)  # fmt: skip
        stage = fit_from(new_free, lambda x: self.train_residual(cands, unpack(x, new_free)),
                         self._starts(new, new_free))  # fmt: skip
        res, fitted = stage, new_free
        if len(free) > len(new_free) and not (
            self.cfg.skip_idle_refit and _insignificant(new_free, stage, cands) == new_free
        ):
            # the joint refit lets the accepted effects absorb what the new one now explains; a
            # new one that the data did not move from nominal, with the rest held at their
            # optimum, leaves nothing to absorb, and the trial is rejected as indistinguishable
            x0 = np.array([base[p.key][p.name] if p.key in base else 0.0 for p in free])
            x0[-len(new_free) :] = stage.values
            res = fit_from(free, lambda x: self.train_residual(cands, unpack(x, free)), [x0])
            fitted = free
        params = unpack(res.values, fitted)
        # intervals of the accepted effects held at their values come from the fit they had
        ci: Params = {k: dict(v) for k, v in (warm.ci.items() if warm else ()) if k in params}
        for p, w in zip(fitted, res.ci, strict=True):
            ci.setdefault(p.key, {})[p.name] = float(w)
        insignificant = [p.label for p in _insignificant(fitted, res, cands)]
        return FitResult(cands, params, ci, res.cost, res.n_res, self.held_chi2n(cands, params),
                         res.at_bound, insignificant)  # fmt: skip


def _insignificant(
    free: list[FreeParam], res: FitOutput, cands: tuple[Candidate, ...]
) -> list[FreeParam]:
    """The parameters whose fitted value lies within its 95 % interval of nominal; a
    displacement (``vector`` effect) is doubtful only when none of its components is seen."""
    out = [p for p, v, w in zip(free, res.values, res.ci, strict=True) if abs(v - p.nominal) <= w]
    for c in cands:
        if lib.how(c.effect).vector and not all(p in out for p in free if p.key == c.key):
            out = [p for p in out if p.key != c.key]
    return out
