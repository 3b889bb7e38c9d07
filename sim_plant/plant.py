"""SimPlant: a MuJoCo twin of a RobotSpec behind named accessors (nothing above indexes qpos).

The motor driver (``driver``) runs natively inside MuJoCo; effects plug in through the hooks of
``effects.base``. Data is kept in the "after mj_step1" state, so sensors, tensions and positions
always describe the same instant; commands take effect at the next step.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from robot.postures import rest_posture
from schemas.messages import RUPTURE_KINDS, RuptureKind
from schemas.robot import RobotSpec
from sim_plant.driver import TUNABLE, Rupture, apply_ruptures, set_command, set_drives
from sim_plant.effects import Effect, Reading, make_effect
from sim_plant.mjcf import MOTOR_BRANCH_M
from sim_plant.model import PlantIds, RouteProbe, compile_model, plant_ids
from sim_plant.statics import StaticsCommander


class PlantError(ValueError):
    """A bad command or request to the plant (shape, finiteness, unknown muscle, state)."""


class NoiseSpec(BaseModel):
    """Gaussian sensor noise, one standard deviation per channel (0 = none)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    theta_rad: float = Field(0.0, ge=0.0, description="joint encoder noise [rad]")
    tension_n: float = Field(0.0, ge=0.0, description="loadcell noise [N]")
    length_mm: float = Field(0.0, ge=0.0, description="motor encoder noise [mm]")


class SimPlant:
    """One twin: ``reset``, then ``set_length_command`` / ``advance_period`` / ``read``."""

    def __init__(
        self,
        spec: RobotSpec,
        *,
        effects: list[Effect] | None = None,
        noise: NoiseSpec | None = None,
        seed: int = 0,
    ) -> None:
        self.base_spec = spec
        self.noise = noise or NoiseSpec()
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._effects: dict[tuple[str, int | None], Effect] = {}
        for e in effects or []:
            e.check(spec)
            self._effects[e.key] = e
        M = spec.M
        self._l_ref_mm = np.zeros(M)
        self._ruptures: dict[int, Rupture] = {}
        self._origin_adjust_mm = np.zeros(M)
        self.encoder_offset_mm = np.zeros(M)
        self._extra_tension_n = np.zeros(M)
        self._extra_used = False
        self._steps = 0
        self._cache: Reading | None = None
        self._compile()
        self.reset()

    # -- model building -----------------------------------------------------------------
    def _compile(self) -> None:
        spec = self.base_spec
        for e in self._effects.values():
            spec = e.on_spec(spec)
        self.spec = spec
        self.model = compile_model(spec)
        self.data = mujoco.MjData(self.model)
        self.ids: PlantIds = plant_ids(self.model, spec)
        self._compiled = {f: getattr(self.model, f).copy() for f in TUNABLE}
        travel = self._compiled["jnt_range"][self.ids.motor_joint]
        self._travel_m = (travel[:, 0].copy(), travel[:, 1] - 1e-3)
        self._probe = RouteProbe(spec, self.model)
        self._statics = StaticsCommander(spec, self._probe)
        self.dt_s = float(self.model.opt.timestep)
        self._step_ns = round(self.dt_s * 1e9)
        self._period_steps = max(1, round(spec.control.period_s / self.dt_s))
        self._apply_model()

    def _recompile(self) -> None:
        saved = (self.data.qpos.copy(), self.data.qvel.copy(), self.data.time)
        self._compile()
        self.data.qpos[:], self.data.qvel[:], self.data.time = saved
        self._refresh()

    def _apply_model(self) -> None:
        m = self.model
        for f, v in self._compiled.items():
            getattr(m, f)[...] = v
        self.encoder_offset_mm[:] = 0.0
        for e in self._effects.values():
            e.on_model(m, self)
        apply_ruptures(m, self.ids, self._ruptures)
        self._apply_drives()

    def _offset_mm(self) -> np.ndarray:
        """What the motor encoder adds to 1000 * s: re-initialisations and encoder effects."""
        return self._origin_adjust_mm + self.encoder_offset_mm

    def _apply_drives(self) -> None:
        locked = [
            i
            for i, r in self._ruptures.items()
            if r.hold_length_mm is not None or r.kind == "motor_off"
        ]
        set_drives(self.model, self.ids, self.spec.control, self._offset_mm(), locked)
        self._apply_command()

    def _apply_command(self) -> None:
        set_command(
            self.model,
            self.data,
            self.ids,
            self.spec.control,
            self._l_ref_mm,
            self._offset_mm(),
            self._travel_m,
        )

    def _refresh(self) -> None:
        """Recompute the current instant after a state or parameter change (no time passes)."""
        mujoco.mj_step1(self.model, self.data)
        self._cache = None

    # -- lifecycle ------------------------------------------------------------------------
    def reset(self, theta_rad: np.ndarray | None = None, seed: int | None = None) -> Reading:
        """Intact robot at rest near ``theta_rad`` (default: nominal), time 0; returns a reading.

        The wires are pre-tensioned with the wrapped-route statics of that posture and the
        commands hold it; the twin then settles freely for half a second before time restarts.
        """
        if seed is not None:
            self._seed = seed
        self._rng = np.random.default_rng(self._seed)
        theta = self._posture(theta_rad)
        if self._ruptures or self._origin_adjust_mm.any():
            self._ruptures.clear()
            self._origin_adjust_mm[:] = 0.0
            self._apply_model()
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.ids.joint_qpos] = theta
        l_ref, f = self._statics.command_mm(theta)
        for i in range(self.spec.M):
            self._tension_motor(i, f[i], theta)
        self._l_ref_mm = np.clip(l_ref, *self.spec.control.length_range_mm)
        self._apply_drives()
        for e in self._effects.values():
            e.on_reset(self)
        self._refresh()
        self.step(round(0.5 / self.dt_s))
        self.data.time = 0.0
        self._steps = 0
        self._cache = None
        for e in self._effects.values():  # again: time restarts, the settling is not history
            e.on_reset(self)
        return self.read()

    def _posture(self, theta_rad: np.ndarray | None) -> np.ndarray:
        if theta_rad is None:
            return rest_posture(self.spec)
        theta = self._vector(theta_rad, self.spec.D, "theta_rad")
        lo, hi = np.array(self.spec.joint_ranges_rad()).T
        if np.any(theta < lo) or np.any(theta > hi):
            raise PlantError(f"theta_rad {theta.tolist()} outside the joint ranges")
        return theta

    def _tension_motor(self, i: int, f_n: float, theta: np.ndarray) -> None:
        """Place motor i so its wire carries f_n at posture theta (at rest)."""
        route_m = self._probe.route_lengths_mm(theta[None])[0, i] / 1000.0
        stretch_m = self.spec.muscles[i].elastic.stretch_m(f_n)
        rest_m = self.model.tendon_lengthspring[self.ids.tendon[i], 1]
        self.data.qpos[self.ids.motor_qpos[i]] = route_m + MOTOR_BRANCH_M - rest_m - stretch_m
        self.data.qvel[self.ids.motor_dof[i]] = 0.0

    @staticmethod
    def _vector(x: Any, n: int, name: str) -> np.ndarray:
        v = np.asarray(x, dtype=float).reshape(-1)
        if v.shape != (n,):
            raise PlantError(f"{name}: expected {n} values, got {v.size}")
        if not np.all(np.isfinite(v)):
            raise PlantError(f"{name}: values must be finite, got {v.tolist()}")
        return v

    # -- commands and time ----------------------------------------------------------------
    def set_length_command(self, l_ref_mm: np.ndarray) -> None:
        """Hold l_ref [mm] (M,) until changed; clipped to the commandable length range."""
        v = self._vector(l_ref_mm, self.spec.M, "l_ref_mm")
        self._l_ref_mm = np.clip(v, *self.spec.control.length_range_mm)
        # no refresh: readings do not depend on the command; the moved over-wind stop is
        # picked up by the next step's position stage
        self._apply_command()

    @property
    def l_ref_mm(self) -> np.ndarray:
        return self._l_ref_mm.copy()

    def step(self, n: int = 1) -> None:
        """Advance n physics steps."""
        m, d = self.model, self.data
        stepping = [e for e in self._effects.values() if e.steps()] if self._effects else []
        if not stepping and not self._extra_used:
            mujoco.mj_step2(m, d)
            if n > 1:
                mujoco.mj_step(m, d, nstep=n - 1)
            mujoco.mj_step1(m, d)
            self._steps += n
        else:
            for _ in range(n):  # time_s, t_ns and readings advance step by step for the hooks
                self._extra_tension_n[:] = 0.0
                d.qfrc_applied[:] = 0.0
                self._cache = None
                for e in stepping:
                    e.before_step(self)
                mujoco.mj_step2(m, d)
                mujoco.mj_step1(m, d)
                self._steps += 1
            self._extra_used = bool(stepping)
        self._cache = None

    def advance_period(self) -> Reading:
        """One control period (spec.control.period_s); returns the new reading."""
        self.step(self._period_steps)
        return self.read()

    @property
    def time_s(self) -> float:
        return self._steps * self.dt_s

    @property
    def t_ns(self) -> int:
        return self._steps * self._step_ns

    def add_tension_n(self, index: int, f_n: float) -> None:
        """Extra wire force of muscle ``index`` for the coming step (effects' before_step)."""
        r = self._ruptures.get(index)
        if r is not None and r.kind == "a":
            return
        self._extra_used = True
        self._extra_tension_n[index] += f_n
        J = np.zeros(self.model.nv)
        t = self.ids.tendon[index]
        # the sparsity pattern lives on the model, the values on the data (mujoco >= 3.6)
        adr, nnz = self.model.ten_J_rowadr[t], self.model.ten_J_rownnz[t]
        J[self.model.ten_J_colind[adr : adr + nnz]] = self.data.ten_J[adr : adr + nnz]
        self.data.qfrc_applied[:] -= J * f_n

    # -- readings -------------------------------------------------------------------------
    def true_joint_angles(self) -> np.ndarray:
        return np.array(self.data.qpos[self.ids.joint_qpos])

    def true_tensions_n(self) -> np.ndarray:
        return np.asarray(self.data.qfrc_spring[self.ids.motor_dof] + self._extra_tension_n)

    def true_muscle_lengths(self) -> np.ndarray:
        """Route - stretch - the spec's length origin [mm]: an ideal, never re-zeroed encoder."""
        shift = np.array([r.offset_mm if r.kind == "b" else 0.0 for r in self._rupture_list()])
        return np.asarray(self.data.qpos[self.ids.motor_qpos] * 1000.0 + shift)

    def _rupture_list(self) -> list[Rupture]:
        return [self._ruptures.get(i, Rupture("b")) for i in range(self.spec.M)]

    def raw_reading(self) -> Reading:
        """Sensors before sensor-side effects and noise (the motor encoder includes its offsets)."""
        length = self.data.qpos[self.ids.motor_qpos] * 1000.0 + self._offset_mm()
        for i, r in self._ruptures.items():
            if r.hold_length_mm is not None:
                length[i] = r.hold_length_mm
        theta = self.data.sensordata[: self.spec.D].copy()
        return Reading(self.t_ns, theta, self.true_tensions_n(), length)

    def read(self) -> Reading:
        """The measured sensor frame (effects and noise applied), the same until time moves."""
        if self._cache is None:
            r = self.raw_reading()
            for e in self._effects.values():
                r = e.on_reading(r, self)
            self._cache = self._noisy(r)
        return self._cache.copy()

    def _noisy(self, r: Reading) -> Reading:
        n = self.noise
        if not (n.theta_rad or n.tension_n or n.length_mm):
            return r
        g = self._rng.standard_normal(self.spec.D + 2 * self.spec.M)
        D, M = self.spec.D, self.spec.M
        return r.replace(
            theta_rad=r.theta_rad + n.theta_rad * g[:D],
            tension_n=r.tension_n + n.tension_n * g[D : D + M],
            length_mm=r.length_mm + n.length_mm * g[D + M :],
        )

    def joint_angles(self) -> np.ndarray:
        return self.read().theta_rad

    def muscle_tensions(self) -> np.ndarray:
        return self.read().tension_n

    def muscle_lengths(self) -> np.ndarray:
        return self.read().length_mm

    def muscle_index(self, number: int) -> int:
        try:
            return self.spec.muscle_index(number)
        except KeyError as exc:
            raise PlantError(exc.args[0]) from None

    # -- rupture injection ----------------------------------------------------------------
    def rupture(
        self,
        number: int,
        kind: RuptureKind,
        offset_mm: float = 0.0,
        hold_length_mm: float | None = None,
    ) -> None:
        """Break muscle ``number``: (a) no force transmitted, (b) wire end off by offset_mm,
        motor_off: its motor gets no current, so the wire stays attached and the joint drives
        the motor; its tension is then the motor's friction and damping, its length follows the
        route.

        (a) with ``hold_length_mm`` locks the motor and holds that length reading instead of
        letting the motor wind under f_bias to the over-wind limit.
        """
        i = self.muscle_index(number)
        if kind not in RUPTURE_KINDS:
            raise PlantError(f"rupture kind must be one of {RUPTURE_KINDS}, got {kind!r}")
        if i in self._ruptures:
            raise PlantError(f"muscle #{number} is already ruptured ({self._ruptures[i].kind})")
        if not np.isfinite(offset_mm) or (kind == "b" and offset_mm == 0.0):
            raise PlantError(f"rupture (b) needs a finite non-zero offset_mm, got {offset_mm}")
        if hold_length_mm is not None and (kind != "a" or not np.isfinite(hold_length_mm)):
            raise PlantError("hold_length_mm is for a rupture (a) and must be finite")
        self._ruptures[i] = Rupture(kind, float(offset_mm) if kind == "b" else 0.0, hold_length_mm)
        if hold_length_mm is not None:
            self.data.qvel[self.ids.motor_dof[i]] = 0.0
        self._apply_model()
        self._refresh()

    def repair(self, number: int) -> None:
        """Muscle ``number`` intact again, re-tensioned at f_bias and its encoder re-zeroed."""
        i = self.muscle_index(number)
        if self._ruptures.pop(i, None) is None:
            raise PlantError(f"muscle #{number} is not ruptured")
        self._origin_adjust_mm[i] = 0.0
        self._apply_model()
        self._tension_motor(i, self.spec.control.f_bias_n, self.true_joint_angles())
        self._refresh()

    def ruptures(self) -> dict[int, Rupture]:
        """Current ruptures by muscle number."""
        return {self.spec.muscles[i].number: r for i, r in sorted(self._ruptures.items())}

    def reinit_length_origin(self, number: int, l_mm: float) -> None:
        """Re-zero muscle ``number``'s encoder so its current reading is ``l_mm``."""
        i = self.muscle_index(number)
        if not np.isfinite(l_mm):
            raise PlantError(f"reinit_length_origin: l_mm must be finite, got {l_mm}")
        self._origin_adjust_mm[i] += float(l_mm) - self.raw_reading().length_mm[i]
        self._apply_drives()
        self._refresh()

    # -- effects --------------------------------------------------------------------------
    def set_effect(self, name: str, **params: Any) -> Effect:
        """Switch effect ``name`` on (or change its parameters); ``muscle=N`` for one muscle."""
        e = make_effect(name, **params)
        e.check(self.base_spec)
        recompile = e.recompiles() or (e.key in self._effects and self._effects[e.key].recompiles())
        self._effects[e.key] = e
        self._effects_changed(recompile)
        e.on_reset(self)
        return e

    def clear_effect(self, name: str, muscle: int | None = None) -> None:
        """Switch off effect ``name`` (every instance, or the one on ``muscle``)."""
        keys = [k for k in self._effects if k[0] == name and (muscle is None or k[1] == muscle)]
        if not keys:
            raise PlantError(f"effect {name!r} is not active")
        recompile = any(self._effects.pop(k).recompiles() for k in keys)
        self._effects_changed(recompile)

    def active_effects(self) -> list[dict[str, Any]]:
        return [e.describe() for e in self._effects.values()]

    def _effects_changed(self, recompile: bool) -> None:
        if recompile:
            self._recompile()
        else:
            self._apply_model()
            self._refresh()

    # -- evaluation helpers ---------------------------------------------------------------
    def route_lengths_mm(self, theta_rad: np.ndarray) -> np.ndarray:
        """True wrapped route lengths [mm] at postures (N, D), from this twin's model."""
        return self._probe.route_lengths_mm(theta_rad)

    def hold_command_mm(self, theta_rad: np.ndarray) -> np.ndarray:
        """l_ref [mm] holding ``theta_rad`` by the wrapped-route statics (nominal origins)."""
        return self._statics.command_mm(self._posture(theta_rad))[0]
