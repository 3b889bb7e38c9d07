"""The candidate library: every registry effect that applies to the robot, per muscle where the
effect is per-muscle, with how to fit it (which parameters, their scale and a probe value).

Selector parameters (``joint``, ``wrap``, ``body``) are discrete: each value is a candidate of its
own (the effect on every joint, and on joint 1, 2, ... where the robot has more than one), so the
selection says where the effect sits. Shape parameters without a signature of their own
(hysteresis yield) stay at their default; everything else an effect declares is fitted. An effect
missing from ``_HOW`` is fitted in all of its float parameters, probed at its default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.robot import RobotSpec
from sim_plant.effects import REGISTRY, effect_class
from sim_plant.gap.fit import FreeParam
from sim_plant.gap.select import Candidate


@dataclass(frozen=True)
class How:
    """name -> (scale, probe value, nominal value meaning 'no effect'). ``vector``: the
    parameters are the components of one displacement (a point's dx, dy, dz; an axis' two
    tilts), judged together: a component the data does not see (a point moved along the hinge
    axis changes lengths only to second order) does not make the whole displacement doubtful."""

    fit: dict[str, tuple[float, float, float]]
    vector: bool = False


_HOW: dict[str, How] = {
    "routing_friction": How({"friction_n": (1.0, 2.0, 0.0)}),
    "capstan_friction": How({"mu_theta": (0.05, 0.1, 0.0)}),
    "joint_damping": How({"damping_nms_per_rad": (0.2, 0.5, 0.0)}),
    "joint_friction": How({"friction_nm": (0.1, 0.3, 0.0)}),
    "elastic_hysteresis": How({"force_n": (1.0, 3.0, 0.0)}),
    "stiffness_law": How({"k1_scale": (0.1, 1.3, 1.0), "k2_scale": (0.1, 1.3, 1.0)}),
    "wrap_radius": How({"scale": (0.05, 1.2, 1.0)}),
    "encoder_offset": How({"offset_mm": (1.0, 5.0, 0.0)}),
    "loadcell_bias": How({"bias_n": (1.0, 2.0, 0.0)}),
    "loadcell_gain": How({"gain": (0.05, 1.1, 1.0)}),
    "sensor_delay": How({"delay_ms": (5.0, 20.0, 0.0)}),
    "payload_mass": How({"mass_kg": (0.1, 0.5, 0.0)}),
    "temperature_drift": How({"beta_per_k": (0.002, -0.01, 0.0)}),
    # geometry (sim_plant/effects/geometry.py)
    "attachment_offset": How({f"d{a}_mm": (1.0, 5.0, 0.0) for a in "xyz"}, vector=True),
    "link_length": How({"scale": (0.05, 1.1, 1.0)}),
    "link_mass": How({"scale": (0.05, 1.1, 1.0)}),
    "joint_axis_tilt": How(
        {"tilt_a_deg": (1.0, 3.0, 0.0), "tilt_b_deg": (1.0, 3.0, 0.0)}, vector=True
    ),
    "joint_encoder_offset": How({"offset_deg": (0.2, 1.0, 0.0)}),
    "backlash": How({"play_deg": (0.2, 1.0, 0.0)}),
}

_SELECTORS = {"joint", "wrap", "body", "point"}


@dataclass(frozen=True)
class Equivalent:
    """An effect that gives the very same sensor data as a library candidate (so it is not fitted
    on its own): ``name`` with ``param`` = ``factor`` * the candidate's ``of`` parameter, valid
    when that value lies in the effect's range."""

    name: str
    param: str
    of: str
    factor: float


# slack x0 moves the length at which the wire goes taut exactly as an encoder offset -x0 does,
# since the stiffness loop closes on the encoder (tests/gap/test_library.py checks the identity)
EQUIVALENT: dict[str, list[Equivalent]] = {
    "encoder_offset": [Equivalent("slack", "slack_mm", "offset_mm", -1.0)],
}
NOT_FITTED = {e.name for eqs in EQUIVALENT.values() for e in eqs}


def equivalents(effect: str, params: dict[str, float]) -> list[dict[str, object]]:
    """The other effects that explain a fitted candidate equally well, with their values."""
    out: list[dict[str, object]] = []
    for eq in EQUIVALENT.get(effect, []):
        value = eq.factor * params[eq.of]
        p = REGISTRY[eq.name].params[eq.param]
        if (p.min is None or value >= p.min) and (p.max is None or value <= p.max):
            out.append({"name": eq.name, "params": {eq.param: value}})
    return out


# what data tells two look-alikes apart, for the pairs that are known to fit alike (the report
# says it and offers ``gap record --program separate:A,B``); any other tie gets the generic text
SEPARATE_BY: dict[frozenset[str], str] = {
    frozenset({"payload_mass", "link_length"}): (
        "both add gravity torque in proportion to sin(theta); a payload at the tip adds more "
        "inertia for the same torque than a longer link does, so fast moves and quick reversals "
        "over the whole range (high joint acceleration at the same postures) separate them"
    ),
    frozenset({"payload_mass", "link_mass"}): (
        "a payload sits at the tip, a heavier link at its centre of mass: the same static torque "
        "needs different inertia, so fast moves and quick reversals separate them"
    ),
    frozenset({"link_length", "link_mass"}): (
        "a longer link moves its centre of mass out (more torque, more inertia about the joint), "
        "a heavier one scales both at the same place: fast moves and reversals separate them"
    ),
    frozenset({"encoder_offset", "slack"}): (
        "identical in every sensor channel while the stiffness loop closes on the motor encoder: "
        "no recording of this kind separates them; measure the slack with the loop open (wind "
        "the motor at zero tension and note where the tension starts to rise)"
    ),
    frozenset({"encoder_offset", "joint_encoder_offset"}): (
        "a muscle-length offset moves one muscle's length reading and its tension through the "
        "loop, a joint-angle offset only the angle: postures over the whole range at several "
        "co-contraction levels separate them"
    ),
    frozenset({"encoder_offset", "attachment_offset"}): (
        "a route point on a fixed body moved along the wire's line changes the muscle length by "
        "a constant, as an encoder offset does; only its move across the line changes the moment "
        "arm with posture: postures over the whole range separate that part, nothing separates "
        "a move along the line (measure the point on the robot)"
    ),
    frozenset({"joint_friction", "routing_friction"}): (
        "over a constant moment arm route friction F is joint friction F r exactly; only a muscle "
        "whose moment arm changes with posture, or load changes at a fixed posture, separate them"
    ),
    frozenset({"routing_friction", "capstan_friction"}): (
        "both resist a wire sliding over its route; capstan friction grows with the tension "
        "(T (e^(mu theta) - 1)), route friction does not: the same moves at several "
        "co-contraction levels separate them"
    ),
    frozenset({"sensor_delay", "joint_damping"}): (
        "both lag fast motion; a delay shifts every channel in time, damping only slows the "
        "joint: fast moves separate them"
    ),
}
GENERIC_SEPARATION = (
    "excitation that varies posture, speed and load independently over a wider range (longer "
    "recordings with fast and slow moves) separates most look-alikes"
)


# pairs no recording of this kind (the stiffness loop closed on the motor encoder) separates:
# ``gap record --program separate:A,B`` refuses them and a look-alike of them names no program
INSEPARABLE: set[frozenset[str]] = {frozenset({"encoder_offset", "slack"})}


# the same effect in two places (two route points of one muscle): no program of two effects
SAME_EFFECT_SEPARATION = (
    "the same effect in two places: over a constant moment arm (a wire on its wrap through the "
    "whole range) a move of either end along the wire changes its length by the same constant; "
    "postures where the wire leaves its wrap separate them, or measure the points on the robot"
)


def separation(a: str, b: str) -> str:
    """What data would tell effects ``a`` and ``b`` apart."""
    if a == b:
        return SAME_EFFECT_SEPARATION
    return SEPARATE_BY.get(frozenset({a, b}), GENERIC_SEPARATION)


def separating_program(a: str, b: str) -> str | None:
    """The ``gap record --program`` value aimed at telling ``a`` and ``b`` apart (None where no
    recording of this kind can, and for one effect in two places)."""
    return None if a == b or frozenset({a, b}) in INSEPARABLE else f"separate:{a},{b}"


def known_look_alikes(effect: str) -> list[str]:
    """Effects declared to fit like ``effect`` (``SEPARATE_BY``, ``EQUIVALENT``), sorted."""
    out = {n for pair in SEPARATE_BY if effect in pair for n in pair}
    for of, eqs in EQUIVALENT.items():
        for eq in eqs:
            if effect in (of, eq.name):
                out |= {of, eq.name}
    return sorted(out - {effect})


def declared_alike(a: Candidate, b: Candidate) -> bool:
    """True when candidate ``b`` is a declared look-alike of ``a`` (``known_look_alikes``, on the
    same muscle where both sit on one), or another route point of the same muscle: a wire over
    a constant moment arm (elbow1's extensor over its cylinder) changes length the same way
    whichever end moves."""
    if a.key == b.key:
        return False
    if a.muscle is not None and b.muscle is not None and a.muscle != b.muscle:
        return False
    if a.effect == b.effect:
        return a.muscle is not None and a.selector == "point"
    return b.effect in known_look_alikes(a.effect)


_MIN_LINK_M = 0.05  # a body this short (a gimbal between two hinges) holds no payload


def selector_choices(spec: RobotSpec, effect: str) -> tuple[str, list[int]] | None:
    """The effect's selector parameter and the values worth a candidate of their own (beyond the
    default); None when it has none or the robot offers a single choice."""
    names = [n for n in REGISTRY[effect].params if n in _SELECTORS]
    if not names:
        return None
    sel = names[0]
    if sel == "joint":
        values = list(range(1, spec.D + 1))
    elif sel == "wrap":
        values = list(range(1, len(spec.wraps) + 1))
    else:
        moving = {j.body for j in spec.joints}
        for b in spec.bodies:  # children of moving bodies move too (spec order is parent first)
            if b.parent in moving:
                moving.add(b.name)
        last = len(spec.bodies)  # the default body=0
        values = [
            k + 1
            for k, b in enumerate(spec.bodies)
            if b.name in moving
            and k + 1 != last
            and sum(x * x for x in b.visual_to_m) ** 0.5 >= _MIN_LINK_M
        ]
        return (sel, values) if values else None
    return (sel, values) if len(values) > 1 else None


def how(effect: str) -> How:
    if effect in _HOW:
        return _HOW[effect]
    info = REGISTRY[effect]
    fit = {}
    for name, p in info.params.items():
        if name in _SELECTORS or not isinstance(p.default, float):
            continue
        lo = p.min if p.min is not None else p.default - 1.0
        hi = p.max if p.max is not None else p.default + 1.0
        fit[name] = ((hi - lo) / 20.0, p.default, lo)
    return How(fit)


def needs_missing_input(effect: str, inputs: set[str]) -> bool:
    """True when the effect reads an exogenous channel (temperature) the data does not carry."""
    return not set(effect_class(effect).inputs) <= inputs


def library(
    spec: RobotSpec, exclude: tuple[str, ...] = (), inputs: set[str] | None = None
) -> list[Candidate]:
    """All candidates for ``spec`` in registry order (per muscle in muscle order); effects that
    read a channel missing from ``inputs`` (the recording's exogenous channels) are left out."""
    out: list[Candidate] = []
    for name in sorted(REGISTRY):
        info = REGISTRY[name]
        if name in exclude or name in NOT_FITTED or (info.twins and spec.name not in info.twins):
            continue
        if needs_missing_input(name, inputs or set()):
            continue
        if name == "wrap_radius" and not spec.wraps:
            continue
        if info.per_muscle and "point" in info.params:
            # a route point of a muscle: every point of every muscle is a candidate of its own
            out += [Candidate(name, m.number, "point", k + 1)
                    for m in spec.muscles for k in range(len(m.points))]  # fmt: skip
            continue
        if info.per_muscle:
            out += [Candidate(name, n) for n in spec.muscle_numbers]
            continue
        out.append(Candidate(name))
        choice = selector_choices(spec, name)
        if choice is not None:
            out += [Candidate(name, selector=choice[0], at=v) for v in choice[1]]
    return out


def free_params(cand: Candidate) -> list[FreeParam]:
    info = REGISTRY[cand.effect]
    out = []
    for name, (scale, _probe, nominal) in how(cand.effect).fit.items():
        p = info.params[name]
        lo = float(p.min) if p.min is not None else nominal - 100 * scale
        hi = float(p.max) if p.max is not None else nominal + 100 * scale
        out.append(FreeParam(cand.key, name, lo, hi, scale, nominal))
    return out


def probe(cand: Candidate) -> dict[str, float]:
    return {name: v[1] for name, v in how(cand.effect).fit.items()}


def nominal(cand: Candidate) -> dict[str, float]:
    return {name: v[2] for name, v in how(cand.effect).fit.items()}


def route_friction_as_joint_friction(
    spec: RobotSpec, muscle: int, friction_n: float, theta_rad: np.ndarray, tol: float = 0.02
) -> dict[str, object] | None:
    """Route friction F on a muscle that spans one joint with a constant moment arm r over the
    recorded postures is joint friction F r on that joint, exactly: the data cannot tell them
    apart (elbow1's extensor over its cylinder). None when the moment arm varies by > ``tol``."""
    from sim_plant.model import RouteProbe

    i = spec.muscle_index(muscle)
    G = RouteProbe(spec).moment_jacobian(theta_rad)[:, i, :]  # (N, D) mm/rad
    spans = np.flatnonzero(np.max(np.abs(G), axis=0) > 1e-6)
    if len(spans) != 1:
        return None
    r_mm = np.abs(G[:, spans[0]])
    if r_mm.std() > tol * r_mm.mean():
        return None
    out: dict[str, object] = {
        "name": "joint_friction",
        "params": {"friction_nm": float(friction_n * r_mm.mean() / 1e3)},
    }
    if spec.D > 1:
        out["where"] = {"joint": int(spans[0]) + 1}
    return out
