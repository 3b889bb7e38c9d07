"""The candidate library: every registry effect that applies to the robot, per muscle where the
effect is per-muscle, with how to fit it (which parameters, their scale and a probe value).

Selector parameters (``joint``, ``wrap``, ``body``) stay at their "every one" value and shape
parameters without a signature of their own (hysteresis yield) stay at their default; everything
else an effect declares is fitted. An effect missing from ``_HOW`` is fitted in all of its float
parameters, probed at its default.
"""

from __future__ import annotations

from dataclasses import dataclass

from schemas.robot import RobotSpec
from sim_plant.effects import REGISTRY
from sim_plant.gap.fit import FreeParam
from sim_plant.gap.select import Candidate


@dataclass(frozen=True)
class How:
    """name -> (scale, probe value, nominal value meaning 'no effect')."""

    fit: dict[str, tuple[float, float, float]]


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
}

_SELECTORS = {"joint", "wrap", "body"}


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


def library(spec: RobotSpec, exclude: tuple[str, ...] = ()) -> list[Candidate]:
    """All candidates for ``spec`` in registry order (per muscle in muscle order)."""
    out: list[Candidate] = []
    for name in sorted(REGISTRY):
        info = REGISTRY[name]
        if name in exclude or (info.twins and spec.name not in info.twins):
            continue
        if name == "wrap_radius" and not spec.wraps:
            continue
        if info.per_muscle:
            out += [Candidate(name, n) for n in spec.muscle_numbers]
        else:
            out.append(Candidate(name))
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
