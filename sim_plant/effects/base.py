"""The hook protocol every named physical effect plugs into.

An effect is a small object with a ``name``, validated ``params`` (a pydantic model declared on the
class as ``Params``) and, for per-muscle effects, an optional ``muscle`` number (``None`` = every
muscle). The plant calls four hooks, in the order the effects were switched on:

``on_spec(spec) -> spec``
    Geometry and mass edits before the MJCF is compiled (wrap radius, payload mass, a new elastic
    law). Overriding this hook makes switching the effect recompile the model.
``on_model(model, plant)``
    After every compile and after every change of the active effects, on a model whose tunable
    coefficients (``driver.TUNABLE``) were first restored to their compiled values: damping,
    frictionloss, tendon stiffness, and the plant's ``encoder_offset_mm`` array (what the motor
    encoder adds to the true length; the low-level loop sees it too, as on hardware).
``before_step(plant)``
    Once per physics step, with positions, velocities and sensors of the coming step consistent
    (between ``mj_step1`` and ``mj_step2``): state-dependent coefficients such as capstan friction
    (route ``frictionloss`` = mu * f) or an extra wire force through ``plant.add_tension_n``
    (hysteresis). A sensor delay buffers ``plant.raw_reading()`` here.
``on_reading(reading, plant) -> reading``
    On every sensor read, sensor side only: loadcell bias/gain, delay. Returns a new reading.

Effects that depend on a quantity outside the twin's state (``inputs``, e.g. the temperature of
the elastic elements) are told its value before each control period through ``set_input``; the
gap workflow records such a channel next to the sensor frames and replays it.

What the plant offers an effect (and nothing above ``sim_plant`` touches): ``plant.model``,
``plant.data``, ``plant.spec`` (after ``on_spec``), ``plant.ids`` (tendon, route-friction tendon,
motor dof, joint dof and body ids by array index), ``plant.muscle_index(number)``,
``plant.true_tensions_n()``, ``plant.true_muscle_lengths()``, ``plant.raw_reading()``,
``plant.add_tension_n(index, f_n)``, ``plant.encoder_offset_mm``, ``plant.dt_s``, ``plant.time_s``.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

if TYPE_CHECKING:
    import mujoco

    from schemas.robot import RobotSpec
    from sim_plant.plant import SimPlant


class EffectError(ValueError):
    """A bad effect name, parameter or muscle number."""


@dataclasses.dataclass(frozen=True)
class Reading:
    """One sensor frame in physical units: plant time, joint angles, tensions, lengths."""

    t_ns: int
    theta_rad: np.ndarray
    tension_n: np.ndarray
    length_mm: np.ndarray

    def replace(self, **changes: Any) -> Reading:
        return dataclasses.replace(self, **changes)

    def copy(self) -> Reading:
        return Reading(
            self.t_ns, self.theta_rad.copy(), self.tension_n.copy(), self.length_mm.copy()
        )


def param(default: float, unit: str, ge: float, le: float, description: str) -> Any:
    """A pydantic field for an effect parameter carrying its unit and valid range."""
    return Field(default, ge=ge, le=le, description=description, json_schema_extra={"unit": unit})


class EffectParams(BaseModel):
    """Base of every effect's ``Params`` model: strict, immutable, no unknown names."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class Effect:
    """Base class of the named physical effects. Subclasses set the class attributes below."""

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    Params: ClassVar[type[EffectParams]] = EffectParams
    per_muscle: ClassVar[bool] = False
    twins: ClassVar[tuple[str, ...]] = ("elbow1", "arm5")
    inputs: ClassVar[tuple[str, ...]] = ()  # exogenous channels the effect reads (set_input)
    # True for a correction of the robot's own geometry or mass distribution (``on_spec`` only):
    # a corrected model carries it in its robot description, where the geometric model reads it
    geometry: ClassVar[bool] = False

    def __init__(self, muscle: int | None = None, **params: Any) -> None:
        if muscle is not None and not self.per_muscle:
            raise EffectError(f"effect {self.name}: takes no muscle number")
        if muscle is not None and (isinstance(muscle, bool) or int(muscle) != muscle or muscle < 1):
            raise EffectError(f"effect {self.name}: muscle must be a number >= 1, got {muscle!r}")
        try:
            self.params = self.Params(**params)
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first["loc"]) or "params"
            raise EffectError(f"effect {self.name}: parameter {where}: {first['msg']}") from None
        self.muscle = None if muscle is None else int(muscle)

    # -- identity -------------------------------------------------------------------------
    @property
    def key(self) -> tuple[str, int | None]:
        """Plants hold at most one instance per (name, muscle)."""
        return (self.name, self.muscle)

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, **self.params.model_dump()}
        if self.muscle is not None:
            out["muscle"] = self.muscle
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.describe()})"

    @classmethod
    def recompiles(cls) -> bool:
        """True when switching this effect needs a new model (it edits the spec)."""
        return cls.on_spec is not Effect.on_spec

    @classmethod
    def steps(cls) -> bool:
        """True when the plant must call ``before_step`` every physics step."""
        return cls.before_step is not Effect.before_step

    # -- helpers for subclasses -----------------------------------------------------------
    def muscle_indices(self, spec: RobotSpec) -> list[int]:
        """Array indices this effect acts on (all muscles when ``muscle`` is None)."""
        if self.muscle is None:
            return list(range(spec.M))
        try:
            return [spec.muscle_index(self.muscle)]
        except KeyError as exc:
            raise EffectError(f"effect {self.name}: {exc.args[0]}") from None

    def check(self, spec: RobotSpec) -> None:
        """Raise ``EffectError`` if this effect cannot act on ``spec`` (e.g. no such muscle)."""
        self.muscle_indices(spec)

    def set_input(self, name: str, value: float) -> None:
        """The current value of exogenous channel ``name`` (one of ``inputs``)."""
        if name not in self.inputs:
            raise EffectError(f"effect {self.name}: no input {name!r}; it reads {self.inputs}")
        setattr(self, f"_input_{name}", float(value))

    def input_value(self, name: str) -> float | None:
        """The last value given through ``set_input`` (None if none was given)."""
        value: float | None = getattr(self, f"_input_{name}", None)
        return value

    # -- hooks (defaults do nothing) --------------------------------------------------------
    def on_spec(self, spec: RobotSpec) -> RobotSpec:
        return spec

    def on_model(self, model: mujoco.MjModel, plant: SimPlant) -> None:
        return None

    def on_reset(self, plant: SimPlant) -> None:
        """Clear internal state (buffers, hysteresis memory) when the plant resets."""
        return None

    def before_step(self, plant: SimPlant) -> None:
        return None

    def on_reading(self, reading: Reading, plant: SimPlant) -> Reading:
        return reading
