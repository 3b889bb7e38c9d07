"""Geometry and mass effects, applied to the robot description before the model is compiled:
a wrap cylinder of another radius, and a payload at the tip of a link."""

from __future__ import annotations

import numpy as np

from schemas.robot import RobotSpec
from sim_plant.effects import register
from sim_plant.effects.base import Effect, EffectError, EffectParams, param


class BodyEffect(Effect):
    """An effect on one body (``body`` = 1-based number in spec order; 0 = the last body)."""

    def _body(self, spec: RobotSpec) -> int:
        b = int(self.params.body)  # type: ignore[attr-defined]
        if b > len(spec.bodies):
            raise EffectError(
                f"effect {self.name}: parameter body: robot has {len(spec.bodies)} bodies, got {b}"
            )
        return len(spec.bodies) - 1 if b == 0 else b - 1

    def check(self, spec: RobotSpec) -> None:
        self._body(spec)


class WrapRadiusParams(EffectParams):
    scale: float = param(1.2, "1", 0.3, 3.0, "factor on the wrap cylinder radius")
    wrap: int = param(0, "wrap number", 0, 32, "1-based wrap geom in spec order; 0 = every wrap")


@register
class WrapRadius(Effect):
    """The routes wrap a cylinder of another radius than drawn: moment arms and lengths change
    where routes wrap, nowhere else."""

    name = "wrap_radius"
    summary = "wrap cylinder radius scaled (route length error where routes wrap)"
    Params = WrapRadiusParams

    def _wraps(self, spec: RobotSpec) -> list[int]:
        w = int(self.params.wrap)  # type: ignore[attr-defined]
        if not spec.wraps:
            raise EffectError(f"effect {self.name}: robot {spec.name} has no wrap geoms")
        if w > len(spec.wraps):
            raise EffectError(
                f"effect {self.name}: parameter wrap: robot has {len(spec.wraps)} wraps, got {w}"
            )
        return list(range(len(spec.wraps))) if w == 0 else [w - 1]

    def check(self, spec: RobotSpec) -> None:
        self._wraps(spec)

    def on_spec(self, spec: RobotSpec) -> RobotSpec:
        s = float(self.params.scale)  # type: ignore[attr-defined]
        wraps = list(spec.wraps)
        for k in self._wraps(spec):
            wraps[k] = wraps[k].model_copy(update={"radius_m": wraps[k].radius_m * s})
        return spec.model_copy(update={"wraps": wraps})


class PayloadParams(EffectParams):
    mass_kg: float = param(0.5, "kg", 0.0, 10.0, "point mass added at the tip of the link")
    body: int = param(0, "body number", 0, 32, "1-based body in spec order; 0 = the last body")


@register
class PayloadMass(BodyEffect):
    """An unmodelled load held at the tip of a link: more gravity torque, more inertia."""

    name = "payload_mass"
    summary = "point payload at the link tip (mass, centre of mass and inertia updated)"
    Params = PayloadParams

    def on_spec(self, spec: RobotSpec) -> RobotSpec:
        m_p = float(self.params.mass_kg)  # type: ignore[attr-defined]
        if m_p == 0.0:
            return spec
        k = self._body(spec)
        b = spec.bodies[k]
        tip, com = np.array(b.visual_to_m), np.array(b.com_m)
        m = b.mass_kg + m_p
        new_com = (b.mass_kg * com + m_p * tip) / m
        # parallel-axis terms of both masses about the new CoM, kept diagonal (principal axes
        # of a link along its own length stay principal to first order)
        inertia = np.array(b.inertia_kgm2)
        for mass, pos in ((b.mass_kg, com), (m_p, tip)):
            d = pos - new_com
            inertia = inertia + mass * (d @ d - d * d)
        bodies = list(spec.bodies)
        bodies[k] = b.model_copy(
            update={
                "mass_kg": m,
                "com_m": tuple(float(x) for x in new_com),
                "inertia_kgm2": tuple(float(x) for x in inertia),
            }
        )
        return spec.model_copy(update={"bodies": bodies})
