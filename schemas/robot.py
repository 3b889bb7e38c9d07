"""The robot description: one pydantic model read by the twin, the geometric model, every service.

Units are SI unless a field name says otherwise (``*_mm``, ``*_n``, ``*_rad``). Muscles are numbered
from 1 as in the paper (#1 … #M); arrays over muscles are ordered by that number.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

Vec3 = Annotated[tuple[float, float, float], Field(description="x, y, z [m] or a unit axis")]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class BodySpec(_Frozen):
    """A rigid link. Its frame sits at ``pos_m`` in the parent's frame (no rotation)."""

    name: str
    parent: str = Field("world", description="parent body name, or 'world'")
    pos_m: Vec3 = Field(description="origin of this body in the parent frame [m]")
    mass_kg: float = Field(gt=0.0, description="link mass [kg]")
    com_m: Vec3 = Field(description="centre of mass in the body frame [m]")
    inertia_kgm2: Vec3 = Field(description="principal moments of inertia about the CoM [kg m^2]")
    visual_to_m: Vec3 = Field(description="capsule drawn from the body origin to here [m]")
    visual_radius_m: float = Field(0.02, gt=0.0, description="visual capsule radius [m]")


class JointSpec(_Frozen):
    """A hinge joint located at the origin of ``body``."""

    name: str
    body: str = Field(description="the body this hinge moves (relative to its parent)")
    axis: Vec3 = Field(description="hinge axis in the body frame (unit vector)")
    range_rad: tuple[float, float] = Field(description="lower, upper limit [rad]")
    damping_nms_per_rad: float = Field(0.05, ge=0.0, description="baseline viscous damping")
    frictionloss_nm: float = Field(0.0, ge=0.0, description="baseline dry friction [N m]")
    armature_kgm2: float = Field(0.001, ge=0.0, description="reflected rotor inertia [kg m^2]")

    @model_validator(mode="after")
    def _ordered(self) -> JointSpec:
        if not self.range_rad[0] < self.range_rad[1]:
            raise ValueError(f"joint {self.name}: range_rad lower must be below upper")
        return self


class WrapSpec(_Frozen):
    """A wrapping cylinder fixed on a body (cylinders wrap as if infinitely long)."""

    name: str
    body: str
    pos_m: Vec3 = Field(description="cylinder centre in the body frame [m]")
    axis: Vec3 = Field(description="cylinder axis in the body frame (unit vector)")
    radius_m: float = Field(gt=0.0, description="wrap radius [m]")
    half_length_m: float = Field(0.03, gt=0.0, description="visual half length [m]")


class PointSpec(_Frozen):
    """An attachment or relay point of a muscle route, fixed on a body."""

    body: str
    pos_m: Vec3 = Field(description="point in the body frame [m]")


class WrapUse(_Frozen):
    """A muscle passes over ``wrap`` between route points ``after_point`` and ``after_point+1``."""

    wrap: str
    after_point: int = Field(ge=0)
    sidesite_m: Vec3 = Field(
        description="side hint in the wrap's body frame [m], outside the cylinder"
    )


class ElasticLaw(_Frozen):
    """Series nonlinear elastic element: f = k1 x + k2 x^2 for stretch x > 0 [m], else 0."""

    k1_n_per_m: float = Field(gt=0.0, description="linear stiffness [N/m]")
    k2_n_per_m2: float = Field(ge=0.0, description="quadratic stiffness [N/m^2]")

    def stretch_m(self, tension_n: float) -> float:
        """Inverse law: stretch [m] carrying ``tension_n`` [N] (0 for a slack wire)."""
        if tension_n <= 0.0:
            return 0.0
        if self.k2_n_per_m2 == 0.0:
            return tension_n / self.k1_n_per_m
        k1, k2 = self.k1_n_per_m, self.k2_n_per_m2
        return float((-k1 + (k1 * k1 + 4.0 * k2 * tension_n) ** 0.5) / (2.0 * k2))


class MotorSpec(_Frozen):
    """The winding motor, seen as a slide joint paying the wire out (positive = longer muscle)."""

    armature_kg: float = Field(1.0, gt=0.0, description="effective winding inertia [kg]")
    damping_ns_per_m: float = Field(100.0, ge=0.0, description="winding damping [N s/m]")
    frictionloss_n: float = Field(0.5, ge=0.0, description="winding dry friction [N]")
    travel_mm: tuple[float, float] = Field(
        (-250.0, 250.0), description="hard stops of the winding [mm]"
    )


class MuscleSpec(_Frozen):
    """One wire-driven muscle: route points origin → relays → insertion, wraps, elastic element."""

    number: int = Field(ge=1, description="the paper's muscle number (#1 … #M)")
    name: str
    points: list[PointSpec] = Field(min_length=2, description="origin, relay points …, insertion")
    wraps: list[WrapUse] = Field(default_factory=list)
    elastic: ElasticLaw
    rupturable: bool = Field(False, description="the robot stays controllable without this muscle")
    routing_friction_n: float = Field(
        1.0, ge=0.0, description="baseline Coulomb friction along the route [N]"
    )
    length_origin_mm: float = Field(
        description="encoder origin: l_mm = route length [mm] − stretch [mm] − length_origin_mm"
    )
    motor: MotorSpec = Field(default_factory=MotorSpec)


class ControlSpec(_Frozen):
    """Low-level muscle stiffness control and the safety limits every component respects."""

    k_stiff_n_per_mm: float = Field(
        gt=0.0, description="K_stiff of f_send = f_bias + max(0, K (l − l_ref))"
    )
    f_bias_n: float = Field(ge=0.0, description="bias tension f_bias [N]")
    tension_max_n: float = Field(gt=0.0, description="f_send is clipped to this [N]")
    length_range_mm: tuple[float, float] = Field(description="commandable l_ref range [mm]")
    length_rate_max_mm_per_s: float = Field(
        gt=0.0, description="largest accepted l_ref change rate"
    )
    dl_verify_max_mm: float = Field(
        100.0, gt=0.0, description="l_cur may wind at most this past l_ref"
    )
    dl_verify_pull_mm: float = Field(10.0, gt=0.0, description="pull-test shortening of l_ref")
    df_verify_thre_n: float = Field(
        10.0, gt=0.0, description="tension rise meaning 'the muscle works'"
    )
    dl_verify_thre_mm: float = Field(
        30.0, gt=0.0, description="|l_cur − l_ref| above this means (b)"
    )
    period_s: float = Field(0.01, gt=0.0, description="control period: one sensor frame per period")
    timestep_s: float = Field(0.001, gt=0.0, description="physics step")


class RobotSpec(_Frozen):
    """A whole robot: bodies, hinge joints, wrapping geoms, muscles and control constants."""

    name: str = Field(
        pattern=r"^[a-z][a-z0-9_]*$", description="also the bus key prefix rmae/<name>/"
    )
    version: int = Field(1, ge=1)
    description: str = ""
    gravity_m_per_s2: Vec3 = (0.0, 0.0, -9.81)
    bodies: list[BodySpec] = Field(min_length=1)
    joints: list[JointSpec] = Field(min_length=1)
    wraps: list[WrapSpec] = Field(default_factory=list)
    muscles: list[MuscleSpec] = Field(min_length=2)
    control: ControlSpec
    nominal_theta_rad: list[float] | None = Field(None, description="a safe resting posture")
    kind: Literal["robot"] = "robot"

    @property
    def D(self) -> int:  # noqa: N802 - the paper's symbol
        return len(self.joints)

    @property
    def M(self) -> int:  # noqa: N802 - the paper's symbol
        return len(self.muscles)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def muscle_numbers(self) -> list[int]:
        return [m.number for m in self.muscles]

    @property
    def muscle_names(self) -> list[str]:
        return [m.name for m in self.muscles]

    @property
    def rupturable(self) -> list[int]:
        return [m.number for m in self.muscles if m.rupturable]

    def muscle_index(self, number: int) -> int:
        """Array index of muscle ``number`` (1-based paper numbering)."""
        for i, m in enumerate(self.muscles):
            if m.number == number:
                return i
        raise KeyError(f"robot {self.name} has no muscle #{number} (has {self.muscle_numbers})")

    def joint_ranges_rad(self) -> list[tuple[float, float]]:
        return [j.range_rad for j in self.joints]

    def calibration_state(self) -> tuple[list[float], list[float]] | None:
        """(θ_cal [rad], l_cal [mm]) with slack wires, or None without a nominal posture.

        A description's ``length_origin_mm`` zeroes each encoder at ``nominal_theta_rad`` under
        f_bias; with the wires slack the encoders read there the stretch f_bias had put in.
        (The paper's robot was zeroed at θ = 0 with slack wires: its (0, 0, 0) row.)
        """
        if self.nominal_theta_rad is None:
            return None
        f_bias = self.control.f_bias_n
        l_cal = [1000.0 * m.elastic.stretch_m(f_bias) for m in self.muscles]
        return list(self.nominal_theta_rad), l_cal

    @model_validator(mode="after")
    def _consistent(self) -> RobotSpec:
        bodies = {b.name for b in self.bodies}
        for b in self.bodies:
            if b.parent != "world" and b.parent not in bodies:
                raise ValueError(f"body {b.name}: unknown parent {b.parent}")
        for j in self.joints:
            if j.body not in bodies:
                raise ValueError(f"joint {j.name}: unknown body {j.body}")
        wraps = {w.name for w in self.wraps}
        for w in self.wraps:
            if w.body not in bodies:
                raise ValueError(f"wrap {w.name}: unknown body {w.body}")
        numbers = [m.number for m in self.muscles]
        if sorted(numbers) != list(range(1, len(numbers) + 1)) or numbers != sorted(numbers):
            raise ValueError(f"muscles must be numbered 1..M in order, got {numbers}")
        for m in self.muscles:
            for p in m.points:
                if p.body not in bodies and p.body != "world":
                    raise ValueError(f"muscle #{m.number}: point on unknown body {p.body}")
            for u in m.wraps:
                if u.wrap not in wraps:
                    raise ValueError(f"muscle #{m.number}: unknown wrap {u.wrap}")
                if u.after_point >= len(m.points) - 1:
                    raise ValueError(f"muscle #{m.number}: wrap {u.wrap} after the last point")
        if self.nominal_theta_rad is not None and len(self.nominal_theta_rad) != len(self.joints):
            raise ValueError("nominal_theta_rad must have one value per joint")
        return self
