"""Geometry errors of the real robot against its description: a muscle's attachment or relay point
elsewhere, a link of another length or mass, a tilted hinge axis, an offset joint-angle encoder
and play between a joint and its angle sensor.

The first four edit the robot description before the model is compiled (``geometry = True``): the
twin builds its MJCF from the edited description, and a corrected model file carries the edited
description itself, so the geometric model (``robot.geometry``, what RMAE is trained from) gets
the corrected geometry too. The last two act on the joint-angle reading only.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from schemas.robot import RobotSpec
from sim_plant.effects import register
from sim_plant.effects.base import Effect, EffectError, EffectParams, Reading, param
from sim_plant.effects.body import BodyEffect
from sim_plant.effects.joint import HingeEffect

if TYPE_CHECKING:
    from sim_plant.plant import SimPlant


def _vec(x: np.ndarray) -> tuple[float, float, float]:
    return (float(x[0]), float(x[1]), float(x[2]))


class AttachmentOffsetParams(EffectParams):
    dx_mm: float = param(0.0, "mm", -60.0, 60.0, "point shift along its body's x axis")
    dy_mm: float = param(0.0, "mm", -60.0, 60.0, "point shift along its body's y axis")
    dz_mm: float = param(0.0, "mm", -60.0, 60.0, "point shift along its body's z axis")
    point: int = param(0, "point number", 0, 16, "1-based route point (origin = 1); 0 = insertion")


@register
class AttachmentOffset(Effect):
    """A muscle's origin, relay or insertion point sits elsewhere on its body than drawn: route
    length and moment arm change with posture, differently for every point."""

    name = "attachment_offset"
    summary = "a muscle's route point shifted in 3D in its body frame (dx, dy, dz [mm])"
    Params = AttachmentOffsetParams
    per_muscle = True
    geometry = True

    def _point(self, n_points: int) -> int:
        k = int(self.params.point)  # type: ignore[attr-defined]
        if k > n_points:
            raise EffectError(
                f"effect {self.name}: parameter point: muscle has {n_points} points, got {k}"
            )
        return n_points - 1 if k == 0 else k - 1

    def check(self, spec: RobotSpec) -> None:
        for i in self.muscle_indices(spec):
            self._point(len(spec.muscles[i].points))

    def on_spec(self, spec: RobotSpec) -> RobotSpec:
        p = self.params
        d = np.array([p.dx_mm, p.dy_mm, p.dz_mm]) * 1e-3  # type: ignore[attr-defined]
        muscles = list(spec.muscles)
        for i in self.muscle_indices(spec):
            m = muscles[i]
            k = self._point(len(m.points))
            points = list(m.points)
            points[k] = points[k].model_copy(update={"pos_m": _vec(np.array(points[k].pos_m) + d)})
            muscles[i] = m.model_copy(update={"points": points})
        return spec.model_copy(update={"muscles": muscles})


class LinkLengthParams(EffectParams):
    scale: float = param(1.1, "1", 0.5, 2.0, "factor on the link's length (origin to its tip)")
    body: int = param(0, "body number", 0, 32, "1-based body in spec order; 0 = the last body")


@register
class LinkLength(BodyEffect):
    """A link longer or shorter than drawn, of the same mass (a link is weighed, its length is
    taken from the drawing): its centre of mass and tip, and the bodies hanging from it, move
    out along the link, and its moments of inertia across the link grow with the length
    squared. Attachment points on the link stay where they are (measured from the joint)."""

    name = "link_length"
    summary = "link length scaled along the link (same mass; CoM, tip, children, inertia moved)"
    Params = LinkLengthParams
    geometry = True

    def on_spec(self, spec: RobotSpec) -> RobotSpec:
        s = float(self.params.scale)  # type: ignore[attr-defined]
        k = self._body(spec)
        b = spec.bodies[k]
        tip = np.array(b.visual_to_m)
        if np.linalg.norm(tip) < 1e-9:
            raise EffectError(f"effect {self.name}: body {b.name} has no length")
        u = tip / np.linalg.norm(tip)

        def along(x: tuple[float, float, float]) -> tuple[float, float, float]:
            v = np.array(x)
            return _vec(v + (s - 1.0) * float(v @ u) * u)

        # a rod's moment about an axis across it ~ m L^2, about its own axis ~ m r^2
        across = 1.0 - np.abs(u) ** 2  # share of each principal axis across the link
        inertia = np.array(b.inertia_kgm2) * (across * s * s + (1.0 - across))
        bodies = list(spec.bodies)
        bodies[k] = b.model_copy(
            update={"com_m": along(b.com_m), "visual_to_m": along(b.visual_to_m),
                    "inertia_kgm2": _vec(inertia)}
        )  # fmt: skip
        for n, c in enumerate(bodies):
            if c.parent == b.name:
                bodies[n] = c.model_copy(update={"pos_m": along(c.pos_m)})
        return spec.model_copy(update={"bodies": bodies})


class LinkMassParams(EffectParams):
    scale: float = param(1.1, "1", 0.3, 3.0, "factor on the link's mass and inertia")
    body: int = param(0, "body number", 0, 32, "1-based body in spec order; 0 = the last body")


@register
class LinkMass(BodyEffect):
    """A link heavier or lighter than its datasheet (same shape, same centre of mass): gravity
    torque and inertia scale; unlike a payload, it can also be lighter."""

    name = "link_mass"
    summary = "link mass and inertia scaled (centre of mass unchanged)"
    Params = LinkMassParams
    geometry = True

    def on_spec(self, spec: RobotSpec) -> RobotSpec:
        s = float(self.params.scale)  # type: ignore[attr-defined]
        k = self._body(spec)
        b = spec.bodies[k]
        bodies = list(spec.bodies)
        inertia = _vec(np.array(b.inertia_kgm2) * s)
        bodies[k] = b.model_copy(update={"mass_kg": b.mass_kg * s, "inertia_kgm2": inertia})
        return spec.model_copy(update={"bodies": bodies})


def _perpendicular_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors across ``axis``, fixed by it: the first across the body axis the hinge
    is least aligned with (for elbow1's (0, -1, 0) hinge: a = about x, b = about z)."""
    a = axis / np.linalg.norm(axis)
    e = np.eye(3)[int(np.argmin(np.abs(a)))]
    u = np.cross(a, e)
    u /= np.linalg.norm(u)
    return u, np.cross(a, u)


class JointAxisTiltParams(EffectParams):
    tilt_a_deg: float = param(0.0, "deg", -30.0, 30.0, "axis tilted towards the first normal")
    tilt_b_deg: float = param(0.0, "deg", -30.0, 30.0, "axis tilted towards the second normal")
    joint: int = param(0, "joint number", 0, 16, "1-based joint number; 0 = every joint")


@register
class JointAxisTilt(HingeEffect):
    """A hinge axis tilted from its drawing by two small angles: the link swings out of its
    plane, moment arms and the gravity torque change with posture."""

    name = "joint_axis_tilt"
    summary = "hinge axis tilted by two angles (about the two normals of the drawn axis)"
    Params = JointAxisTiltParams
    geometry = True

    def on_spec(self, spec: RobotSpec) -> RobotSpec:
        p = self.params
        ta = np.tan(np.radians(float(p.tilt_a_deg)))  # type: ignore[attr-defined]
        tb = np.tan(np.radians(float(p.tilt_b_deg)))  # type: ignore[attr-defined]
        joints = list(spec.joints)
        for j in self._joints(spec.D):
            a = np.array(joints[j].axis, dtype=float)
            a /= np.linalg.norm(a)
            u, v = _perpendicular_basis(a)
            new = a + ta * u + tb * v
            joints[j] = joints[j].model_copy(update={"axis": _vec(new / np.linalg.norm(new))})
        return spec.model_copy(update={"joints": joints})


class JointEncoderOffsetParams(EffectParams):
    offset_deg: float = param(1.0, "deg", -20.0, 20.0, "added to the true joint angle")
    joint: int = param(0, "joint number", 0, 16, "1-based joint number; 0 = every joint")


@register
class JointEncoderOffset(HingeEffect):
    """The joint-angle encoder's zero is off: theta_meas = theta + offset (sensor only; the
    stiffness loop closes on the muscle lengths, not on this reading)."""

    name = "joint_encoder_offset"
    summary = "joint-angle encoder offset, theta_meas = theta + offset (sensor only)"
    Params = JointEncoderOffsetParams

    def on_reading(self, reading: Reading, plant: SimPlant) -> Reading:
        th = reading.theta_rad.copy()
        th[self._joints(plant.spec.D)] += np.radians(float(self.params.offset_deg))  # type: ignore[attr-defined]
        return reading.replace(theta_rad=th)


class BacklashParams(EffectParams):
    play_deg: float = param(1.0, "deg", 0.0, 10.0, "total play: the dead band's full width")
    joint: int = param(0, "joint number", 0, 16, "1-based joint number; 0 = every joint")


@register
class Backlash(HingeEffect):
    """Play between a joint and its angle sensor (a gear mesh or coupling with a dead band): the
    sensor follows the link only after the play is taken up, so it reads half the play behind
    in the direction of motion and holds still when the motion reverses (a play operator
    updated every physics step). The link itself is driven by the wires and moves freely."""

    name = "backlash"
    summary = "direction-dependent play of the joint-angle sensor (dead band of play_deg)"
    Params = BacklashParams
    _y: np.ndarray | None = None  # the sensor side of the play, per joint

    def on_reset(self, plant: SimPlant) -> None:
        self._y = None

    def _update(self, plant: SimPlant) -> tuple[list[int], np.ndarray]:
        """Take up the play with the link's present angle; (joints, that angle)."""
        idx = self._joints(plant.spec.D)
        q = np.array(plant.data.qpos[plant.ids.joint_qpos[idx]], dtype=float)
        half = 0.5 * np.radians(float(self.params.play_deg))  # type: ignore[attr-defined]
        if self._y is None or len(self._y) != len(idx):
            self._y = q.copy()
        self._y = np.clip(self._y, q - half, q + half)
        return idx, q

    def before_step(self, plant: SimPlant) -> None:
        self._update(plant)

    def on_reading(self, reading: Reading, plant: SimPlant) -> Reading:
        # once more at the reading: the last step moved the link after its before_step
        idx, q = self._update(plant)
        assert self._y is not None
        th = reading.theta_rad.copy()
        th[idx] += self._y - q
        return reading.replace(theta_rad=th)
