"""Friction effects: extra Coulomb friction along a muscle route, capstan (load-proportional)
route friction, and dry friction in the hinges.

Route friction acts on the route-only tendon the twin builds for it, so it resists the wire
sliding over its wraps and relays without touching the motor branch.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from sim_plant.effects import register
from sim_plant.effects.base import Effect, EffectParams, param
from sim_plant.effects.joint import HingeEffect

if TYPE_CHECKING:
    import mujoco

    from sim_plant.plant import SimPlant


class RoutingFrictionParams(EffectParams):
    friction_n: float = param(
        2.0, "N", 0.0, 50.0, "Coulomb friction added to the route baseline (F_c sign(dl/dt))"
    )


@register
class RoutingFriction(Effect):
    """Wire rubbing on its wraps and relay points: tension flips with the sliding direction."""

    name = "routing_friction"
    summary = "extra Coulomb friction along a muscle route (tension loop ~2 F_c wide, rate-free)"
    Params = RoutingFrictionParams
    per_muscle = True

    def on_model(self, model: mujoco.MjModel, plant: SimPlant) -> None:
        f = float(self.params.friction_n)  # type: ignore[attr-defined]
        for i in self.muscle_indices(plant.spec):
            model.tendon_frictionloss[plant.ids.route_tendon[i]] += f


class CapstanFrictionParams(EffectParams):
    mu_theta: float = param(
        0.1, "1", 0.0, 1.5, "capstan exponent mu*theta_wrap: T_in = T_out exp(mu theta sign(dl/dt))"
    )


@register
class CapstanFriction(Effect):
    """Load-dependent route friction: the friction force grows with the wire tension."""

    name = "capstan_friction"
    summary = "capstan route friction, F = T (1 - exp(-mu theta)), updated every step"
    Params = CapstanFrictionParams
    per_muscle = True

    def on_model(self, model: mujoco.MjModel, plant: SimPlant) -> None:
        self._idx = self.muscle_indices(plant.spec)
        route = plant.ids.route_tendon
        self._base = [float(model.tendon_frictionloss[route[i]]) for i in self._idx]
        self._ratio = 1.0 - math.exp(-float(self.params.mu_theta))  # type: ignore[attr-defined]

    def before_step(self, plant: SimPlant) -> None:
        tension = plant.true_tensions_n()
        fl = plant.model.tendon_frictionloss
        for i, base in zip(self._idx, self._base, strict=True):
            fl[plant.ids.route_tendon[i]] = base + self._ratio * max(0.0, float(tension[i]))


class JointFrictionParams(EffectParams):
    friction_nm: float = param(
        0.3, "N m", 0.0, 20.0, "dry friction torque added to the baseline of each hinge"
    )
    joint: int = param(0, "joint number", 0, 16, "1-based joint number; 0 = every joint")


@register
class JointFriction(HingeEffect):
    """Dry friction in the bearings: a torque opposing joint motion, independent of speed."""

    name = "joint_friction"
    summary = "extra Coulomb friction in the hinge joints (tau = -F_c sign(dtheta/dt))"
    Params = JointFrictionParams

    def on_model(self, model: mujoco.MjModel, plant: SimPlant) -> None:
        f = float(self.params.friction_nm)  # type: ignore[attr-defined]
        self._add_per_dof(model.dof_frictionloss, f, plant)
