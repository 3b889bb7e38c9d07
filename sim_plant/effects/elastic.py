"""Effects of the series elastic element: a changed stiffness law, rate-independent hysteresis (a
Bouc-Wen element in parallel with the spring) and slack in the wire (a dead band before load)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sim_plant.effects import register
from sim_plant.effects.base import Effect, EffectParams, param

if TYPE_CHECKING:
    import mujoco

    from sim_plant.plant import SimPlant


class StiffnessLawParams(EffectParams):
    k1_scale: float = param(1.3, "1", 0.2, 5.0, "factor on the linear stiffness k1")
    k2_scale: float = param(1.0, "1", 0.0, 5.0, "factor on the quadratic stiffness k2")
    k3_n_per_m3: float = param(
        0.0, "N/m^3", -1.0e8, 1.0e9, "cubic term added to f = k1 x + k2 x^2 (+ k3 x^3)"
    )


@register
class StiffnessLaw(Effect):
    """The elastic element is stiffer or softer than its datasheet, or has a cubic term."""

    name = "stiffness_law"
    summary = "changed elastic law f = s1 k1 x + s2 k2 x^2 + k3 x^3 (x = stretch [m])"
    Params = StiffnessLawParams
    per_muscle = True

    def on_model(self, model: mujoco.MjModel, plant: SimPlant) -> None:
        p = self.params
        for i in self.muscle_indices(plant.spec):
            t = plant.ids.tendon[i]
            model.tendon_stiffness[t] *= float(p.k1_scale)  # type: ignore[attr-defined]
            model.tendon_stiffnesspoly[t, 0] *= float(p.k2_scale)  # type: ignore[attr-defined]
            model.tendon_stiffnesspoly[t, 1] += float(p.k3_n_per_m3)  # type: ignore[attr-defined]


class HysteresisParams(EffectParams):
    force_n: float = param(3.0, "N", 0.0, 50.0, "hysteretic force amplitude (loop half height)")
    yield_mm: float = param(
        0.1, "mm", 0.01, 20.0, "stretch over which the hysteretic force builds up"
    )


@register
class ElasticHysteresis(Effect):
    """A loop in force against stretch whose area does not depend on the stretch rate.

    Bouc-Wen with A = 1, beta = gamma = 1/2, n = 1: dz = dx/x_y (1 - (sign(dx z)/2 + 1/2)|z|),
    so z stays in [-1, 1]; the wire carries F_h z extra while taut, nothing while slack.
    """

    name = "elastic_hysteresis"
    summary = "Bouc-Wen hysteresis of the elastic element (F_h z, z from the stretch history)"
    Params = HysteresisParams
    per_muscle = True
    _z: np.ndarray  # the Bouc-Wen state per muscle, set on the first model

    def on_model(self, model: mujoco.MjModel, plant: SimPlant) -> None:
        self._idx = self.muscle_indices(plant.spec)
        if not hasattr(self, "_z") or len(self._z) != len(self._idx):
            self._z = np.zeros(len(self._idx))

    def on_reset(self, plant: SimPlant) -> None:
        self._z = np.zeros(len(self.muscle_indices(plant.spec)))

    def before_step(self, plant: SimPlant) -> None:
        f_h = float(self.params.force_n)  # type: ignore[attr-defined]
        x_y = float(self.params.yield_mm) * 1e-3  # type: ignore[attr-defined]
        dt = plant.dt_s
        tension = plant.true_tensions_n()
        vel = plant.data.ten_velocity
        for k, i in enumerate(self._idx):
            dx = float(vel[plant.ids.tendon[i]]) * dt
            z = self._z[k]
            z += dx / x_y * (1.0 - (0.5 * np.sign(dx * z) + 0.5) * abs(z))
            self._z[k] = min(1.0, max(-1.0, z))
            if tension[i] > 0.0:
                # a wire can only pull: the loop may not take the tension below zero
                plant.add_tension_n(i, max(f_h * self._z[k], -float(tension[i])))


class SlackParams(EffectParams):
    slack_mm: float = param(
        3.0, "mm", 0.0, 30.0, "wire slack: the element carries nothing until stretched this much"
    )


@register
class Slack(Effect):
    """Slack in the wire: a dead band of ``slack_mm`` before the elastic element takes load,
    f = k(max(0, x - x0)). The motor winds (the length changes) with no tension and no joint
    motion until the slack is taken up.

    With the stiffness loop closed on the motor encoder, this is the same, in every sensor
    channel, as an encoder offset of -x0 (both move the length at which the wire goes taut): the
    gap workflow names it as that and reports slack as the equivalent reading.
    """

    name = "slack"
    summary = "wire slack, dead band x0 before the elastic element takes load (f = k max(0, x-x0))"
    Params = SlackParams
    per_muscle = True

    def on_model(self, model: mujoco.MjModel, plant: SimPlant) -> None:
        x0_m = float(self.params.slack_mm) * 1e-3  # type: ignore[attr-defined]
        for i in self.muscle_indices(plant.spec):
            model.tendon_lengthspring[plant.ids.tendon[i], 1] += x0_m
