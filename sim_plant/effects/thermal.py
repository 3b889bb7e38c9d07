"""Temperature drift of the elastic elements: k(T) = k0 (1 + beta (T - T0)).

The temperature is not part of the twin's state: the effect reads it as an input
(``set_input("temperature_c", T)``), which the gap workflow takes from the recording's
temperature channel. A real robot logs it from a sensor at the elastic elements or in the motor
drivers; without such a channel the drift is a slow change in time that no state explains, and the
workflow does not try this effect (the report says so).

When nothing feeds it (a twin run on its own), the temperature follows a warm-up from ``t0_c`` by
``warmup_k`` with time constant ``warmup_tau_s``, the way motors and wires heat in a session.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from sim_plant.effects import register
from sim_plant.effects.base import Effect, EffectParams, param

if TYPE_CHECKING:
    import mujoco

    from sim_plant.plant import SimPlant

TEMPERATURE = "temperature_c"


class TemperatureDriftParams(EffectParams):
    beta_per_k: float = param(
        -0.01, "1/K", -0.05, 0.05, "relative stiffness change per kelvin above t0_c"
    )
    t0_c: float = param(25.0, "degC", -20.0, 80.0, "temperature at which the stiffness is nominal")
    warmup_k: float = param(20.0, "K", 0.0, 60.0, "warm-up rise when no temperature is fed in")
    warmup_tau_s: float = param(30.0, "s", 1.0, 3600.0, "warm-up time constant (no feed)")


def warmup_c(t_s: float, t0_c: float, rise_k: float, tau_s: float) -> float:
    """The temperature of a warm-up that starts at ``t0_c`` [degC] and rises by ``rise_k``."""
    return t0_c + rise_k * (1.0 - math.exp(-t_s / tau_s))


@register
class TemperatureDrift(Effect):
    """Every elastic element softens (beta < 0) or stiffens as it warms: k(T) = k0 (1 + b dT)."""

    name = "temperature_drift"
    summary = "stiffness drift with temperature, k(T) = k0 (1 + beta (T - T0)) (needs T as input)"
    Params = TemperatureDriftParams
    inputs = (TEMPERATURE,)

    def temperature_c(self, t_s: float) -> float:
        fed = self.input_value(TEMPERATURE)
        if fed is not None:
            return fed
        p = self.params
        return warmup_c(t_s, p.t0_c, p.warmup_k, p.warmup_tau_s)  # type: ignore[attr-defined]

    def on_model(self, model: mujoco.MjModel, plant: SimPlant) -> None:
        # the base values are taken at the first step, after every effect's on_model and the
        # ruptures: a stiffness law switched on after this effect is scaled too, a cut wire stays 0
        self._t = [int(t) for t in plant.ids.tendon]
        self._base: tuple[np.ndarray, np.ndarray] | None = None
        self._scale = math.nan

    def before_step(self, plant: SimPlant) -> None:
        m = plant.model
        if self._base is None:
            self._base = (
                m.tendon_stiffness[self._t].copy(),
                m.tendon_stiffnesspoly[self._t].copy(),
            )
        p = self.params
        dT = self.temperature_c(float(plant.data.time)) - p.t0_c  # type: ignore[attr-defined]
        scale = max(0.05, 1.0 + p.beta_per_k * dT)  # type: ignore[attr-defined]
        if scale != self._scale:
            self._scale = scale
            m.tendon_stiffness[self._t] = self._base[0] * scale
            m.tendon_stiffnesspoly[self._t] = self._base[1] * scale
