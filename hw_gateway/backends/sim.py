"""The sim backend: a MuJoCo twin (``sim_plant.SimPlant``) behind the Plant contract.

The twin runs the low-level muscle stiffness loop itself, so ``write`` sets l_ref and ``advance``
steps one control period. It reports only what the robot would measure; sim-only controls
(rupture, repair, effects) are offered separately as ``SimControls``.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hw_gateway.contract import OK, Code, Plant, Reading, Result
from schemas.messages import RUPTURE_KINDS
from schemas.robot import RobotSpec


class EffectSetting(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str
    params: dict[str, float] = Field(default_factory=dict)


class SimConfig(BaseModel):
    """Configuration of the sim backend."""

    model_config = ConfigDict(extra="forbid")
    kind: Literal["sim"] = "sim"
    seed: int = Field(0, ge=0, description="seeds sensor noise and everything random in the twin")
    noise_theta_rad: float = Field(0.0, ge=0.0, description="joint encoder noise σ [rad]")
    noise_tension_n: float = Field(0.0, ge=0.0, description="loadcell noise σ [N]")
    noise_length_mm: float = Field(0.0, ge=0.0, description="motor encoder noise σ [mm]")
    effects: list[EffectSetting] = Field(default_factory=list, description="effects switched on")

    def build(self, spec: RobotSpec) -> SimBackend:
        return SimBackend(spec, self)


class SimBackend(Plant):
    """The twin, configured at ``configure`` and reset at ``activate``."""

    def __init__(self, spec: RobotSpec, config: SimConfig | None = None) -> None:
        super().__init__(spec)
        self.config = config or SimConfig()
        self.twin: Any = None

    def _do_configure(self) -> Result:
        # MuJoCo loads only when a sim backend is used
        from sim_plant.plant import NoiseSpec, SimPlant

        c = self.config
        noise = NoiseSpec(
            theta_rad=c.noise_theta_rad, tension_n=c.noise_tension_n, length_mm=c.noise_length_mm
        )
        self.twin = SimPlant(self.spec, noise=noise, seed=c.seed)
        for eff in c.effects:
            self.twin.set_effect(eff.name, **eff.params)
        self.twin.reset()
        return OK

    def _do_read(self) -> Reading:
        r = self.twin.read()
        return Reading(
            int(r.t_ns),
            np.asarray(r.theta_rad, dtype=float),
            np.asarray(r.tension_n, dtype=float),
            np.asarray(r.length_mm, dtype=float),
        )

    def _do_write(self, l_ref_mm: np.ndarray) -> None:
        self.twin.set_length_command(l_ref_mm)

    def _do_advance(self) -> None:
        self.twin.advance_period()

    def _do_set_length_offset(self, number: int, length_mm: float) -> None:
        self.twin.reinit_length_origin(number, length_mm)

    def _do_shutdown(self) -> None:
        self.twin = None

    # --- sim controls ----------------------------------------------------------------------
    def inject_rupture(
        self, number: int, kind: str, offset_mm: float = 0.0, hold_length_mm: float | None = None
    ) -> Result:
        if self.twin is None:
            return Result(Code.REFUSED_STATE, "the twin is not configured")
        if kind not in RUPTURE_KINDS:
            return Result(Code.INVALID, f"rupture kind {kind!r} is not one of {RUPTURE_KINDS}")
        try:
            self.twin.rupture(number, kind, offset_mm=offset_mm, hold_length_mm=hold_length_mm)
        except ValueError as exc:  # sim_plant's PlantError: unknown muscle, already ruptured
            return Result(Code.INVALID, str(exc))
        return OK

    def repair(self, number: int) -> Result:
        if self.twin is None:
            return Result(Code.REFUSED_STATE, "the twin is not configured")
        try:
            self.twin.repair(number)
        except ValueError as exc:
            return Result(Code.INVALID, str(exc))
        return OK

    def set_effect(self, name: str, params: dict[str, Any], enable: bool = True) -> Result:
        if self.twin is None:
            return Result(Code.REFUSED_STATE, "the twin is not configured")
        try:
            if enable:
                self.twin.set_effect(name, **params)
            else:
                self.twin.clear_effect(name, params.get("muscle"))
        except (KeyError, ValueError, TypeError) as exc:
            return Result(Code.INVALID, f"effect {name!r}: {exc}")
        return OK
