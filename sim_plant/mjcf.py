"""MJCF text built from a RobotSpec: links, hinges, wrap cylinders, muscles and their motors.

Each muscle is one spatial tendon in two branches: the anatomical route (origin -> wraps and relay
points -> insertion) and, after ``<pulley divisor="1"/>``, a straight branch to a site on a slide
joint standing for the winding motor, so tendon length = route + D0 - s (s = wire paid out [m]).
The nonlinear elastic element is the tendon's polynomial stiffness with a dead band
``springlength="0 L0"`` (a slack wire carries nothing), where L0 = length_origin_mm/1000 + D0 makes
the encoder length exactly l_mm = 1000 s. A second tendon along the route carries the routing
friction. The stiffness loop is a ``general`` actuator on the motor (see ``plant``); it is written
here with zero gains and tuned after compiling.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from schemas.robot import MuscleSpec, RobotSpec

MOTOR_BRANCH_M = 0.5  # D0: length of the motor branch when no wire is paid out [m]
MOTOR_SPACING_M = 0.05
MOTOR_BASE_M = (-1.0, 0.0, 0.0)


def _v(values: tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{float(x):.12g}" for x in values)


def muscle_tendon(number: int) -> str:
    return f"m{number}"


def route_tendon(number: int) -> str:
    return f"m{number}_route"


def motor_joint(number: int) -> str:
    return f"m{number}_motor"


def _route_path(parent: ET.Element, m: MuscleSpec) -> None:
    wraps = {u.after_point: u for u in m.wraps}
    for k in range(len(m.points)):
        ET.SubElement(parent, "site", site=f"m{m.number}_p{k}")
        if k in wraps:
            u = wraps[k]
            ET.SubElement(parent, "geom", geom=u.wrap, sidesite=f"m{m.number}_side{k}")


def _bodies(spec: RobotSpec, world: ET.Element) -> dict[str, ET.Element]:
    elems: dict[str, ET.Element] = {"world": world}
    pending = list(spec.bodies)
    while pending:
        b = next(b for b in pending if b.parent in elems)
        pending.remove(b)
        e = ET.SubElement(elems[b.parent], "body", name=b.name, pos=_v(b.pos_m))
        ET.SubElement(
            e, "inertial", pos=_v(b.com_m), mass=f"{b.mass_kg:.12g}", diaginertia=_v(b.inertia_kgm2)
        )
        for j in (j for j in spec.joints if j.body == b.name):
            ET.SubElement(
                e,
                "joint",
                name=j.name,
                type="hinge",
                axis=_v(j.axis),
                range=_v(j.range_rad),
                limited="true",
                damping=f"{j.damping_nms_per_rad:.12g}",
                frictionloss=f"{j.frictionloss_nm:.12g}",
                armature=f"{j.armature_kgm2:.12g}",
            )
        ET.SubElement(
            e,
            "geom",
            name=f"{b.name}_visual",
            type="capsule",
            fromto=_v((0, 0, 0, *b.visual_to_m)),
            size=f"{b.visual_radius_m:.12g}",
            rgba="0.75 0.7 0.6 1",
            group="0",
        )
        elems[b.name] = e
    return elems


def _sites(spec: RobotSpec, elems: dict[str, ET.Element]) -> None:
    for w in spec.wraps:
        ET.SubElement(
            elems[w.body],
            "geom",
            name=w.name,
            type="cylinder",
            pos=_v(w.pos_m),
            zaxis=_v(w.axis),
            size=f"{w.radius_m:.12g} {w.half_length_m:.12g}",
            rgba="0.4 0.4 0.8 0.4",
            mass="1e-6",
            group="1",
        )
    wrap_body = {w.name: w.body for w in spec.wraps}
    for m in spec.muscles:
        for k, p in enumerate(m.points):
            ET.SubElement(
                elems[p.body],
                "site",
                name=f"m{m.number}_p{k}",
                pos=_v(p.pos_m),
                size="0.006",
                rgba="0.9 0.2 0.2 1",
            )
        for u in m.wraps:
            ET.SubElement(
                elems[wrap_body[u.wrap]],
                "site",
                name=f"m{m.number}_side{u.after_point}",
                pos=_v(u.sidesite_m),
                size="0.002",
                group="3",
            )


def _motors(spec: RobotSpec, world: ET.Element) -> None:
    for i, m in enumerate(spec.muscles):
        base = (MOTOR_BASE_M[0], MOTOR_BASE_M[1] + MOTOR_SPACING_M * i, MOTOR_BASE_M[2])
        anchor = (base[0] + MOTOR_BRANCH_M, base[1], base[2])
        ET.SubElement(
            world, "site", name=f"m{m.number}_anchor", pos=_v(anchor), size="0.004", group="4"
        )
        body = ET.SubElement(world, "body", name=f"m{m.number}_motor_body", pos=_v(base))
        ET.SubElement(body, "inertial", pos="0 0 0", mass="0.01", diaginertia="1e-6 1e-6 1e-6")
        lo, hi = (x / 1000.0 for x in m.motor.travel_mm)
        ET.SubElement(
            body,
            "joint",
            name=motor_joint(m.number),
            type="slide",
            axis="1 0 0",
            range=_v((lo, hi)),
            limited="true",
            armature=f"{m.motor.armature_kg:.12g}",
            damping=f"{m.motor.damping_ns_per_m:.12g}",
            frictionloss=f"{m.motor.frictionloss_n:.12g}",
            solreflimit="0.005 1",
        )
        ET.SubElement(
            body, "site", name=f"m{m.number}_slider", pos="0 0 0", size="0.004", group="4"
        )


def _tendons(spec: RobotSpec, root: ET.Element) -> None:
    tendon = ET.SubElement(root, "tendon")
    for m in spec.muscles:
        rest_m = m.length_origin_mm / 1000.0 + MOTOR_BRANCH_M
        e = m.elastic
        t = ET.SubElement(
            tendon,
            "spatial",
            name=muscle_tendon(m.number),
            stiffness=f"{e.k1_n_per_m:.12g} {e.k2_n_per_m2:.12g} 0",
            springlength=f"0 {rest_m:.12g}",
            width="0.003",
            rgba="0.8 0.1 0.1 1",
        )
        _route_path(t, m)
        ET.SubElement(t, "pulley", divisor="1")
        ET.SubElement(t, "site", site=f"m{m.number}_anchor")
        ET.SubElement(t, "site", site=f"m{m.number}_slider")
    for m in spec.muscles:
        r = ET.SubElement(
            tendon,
            "spatial",
            name=route_tendon(m.number),
            frictionloss=f"{m.routing_friction_n:.12g}",
            width="0.001",
            rgba="0 0 0 0",
            group="5",
        )
        _route_path(r, m)


def _actuators_and_sensors(spec: RobotSpec, root: ET.Element) -> None:
    act = ET.SubElement(root, "actuator")
    for m in spec.muscles:
        ET.SubElement(
            act,
            "general",
            name=f"m{m.number}_drive",
            joint=motor_joint(m.number),
            gear="-1",
            gaintype="fixed",
            gainprm="0",
            biastype="affine",
            biasprm="0 0 0",
            forcelimited="true",
            forcerange=f"0 {spec.control.tension_max_n:.12g}",
        )
    sens = ET.SubElement(root, "sensor")
    for j in spec.joints:
        ET.SubElement(sens, "jointpos", name=f"{j.name}_pos", joint=j.name)


def build_mjcf(spec: RobotSpec) -> str:
    """The MJCF document for ``spec`` (implicitfast, ``spec.control.timestep_s``)."""
    root = ET.Element("mujoco", model=spec.name)
    ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    ET.SubElement(
        root,
        "option",
        timestep=f"{spec.control.timestep_s:.12g}",
        integrator="implicitfast",
        gravity=_v(spec.gravity_m_per_s2),
    )
    default = ET.SubElement(ET.SubElement(root, "default"), "geom")
    default.set("contype", "0")
    default.set("conaffinity", "0")
    vis = ET.SubElement(root, "visual")
    ET.SubElement(vis, "global", offwidth="800", offheight="600")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos="0 -1 2", dir="0 0.5 -1", directional="true")
    elems = _bodies(spec, world)
    _sites(spec, elems)
    _motors(spec, world)
    _tendons(spec, root)
    _actuators_and_sensors(spec, root)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")
