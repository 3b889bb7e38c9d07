"""The identification suite of the gap workflow: which effects are hidden in which case, and how a
``find`` report is judged against them. ``scripts/bench_gap.py`` runs it over many seeds; the
slow tests in ``tests/gap`` run a few of its cases.

A case is identified when the named effects are exactly the hidden ones (on the same muscle and
the same joint, wrap or body) with every hidden parameter within 10 %, or, where the two are not
separable from the sensors, the declared other one (``NOT_SEPARABLE``; exact equivalents such as
slack = -encoder offset also have their parameter checked through ``library.EQUIVALENT``). A moved
point that the report marks "length change only" (a wire on its wrap over the recorded range,
where the data fixes the length change and not the point) is judged by that length change: within
10 % of the hidden move's over the recorded postures, as an encoder offset is.

The gap is closed when the held-out χ²/N after the fix is at the noise floor (≤ 1.5) and 80 %
smaller than before. That is asked for literally where the gap before is clearly above the noise
(χ²/N ≥ 5): below 5 even a fix down to the floor (χ²/N ≈ 1) cannot make it 80 % smaller (a
stiffness law 30 % off, seen through a tension-controlled wire, starts at 1.1-2.5). There, ≥ 80 %
of the excess over the floor this data allows (the held-out χ²/N of the hidden effects
themselves) must be gone.
Every result carries both numbers and which rule judged it.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from schemas.robot import RobotSpec
from schemas.robots import load_robot
from sim_plant.effects import REGISTRY, make_effect
from sim_plant.gap.data import Measured
from sim_plant.gap.engine import TwinEngine
from sim_plant.gap.find import find
from sim_plant.gap.library import EQUIVALENT, known_look_alikes, selector_choices
from sim_plant.gap.record import record
from sim_plant.gap.select import Candidate, Rules
from sim_plant.model import RouteProbe

# hidden at magnitudes a real robot shows; per-muscle ones get a muscle by seed, effects with a
# selector (joint, wrap, body) a part by seed where the robot has more than one
TRUTH: dict[str, dict[str, float]] = {
    "routing_friction": {"friction_n": 3.0},
    "capstan_friction": {"mu_theta": 0.15},
    "joint_friction": {"friction_nm": 0.2},
    "joint_damping": {"damping_nms_per_rad": 0.3},
    "elastic_hysteresis": {"force_n": 4.0},
    "stiffness_law": {"k1_scale": 1.3, "k2_scale": 0.8},
    "wrap_radius": {"scale": 1.15},
    "encoder_offset": {"offset_mm": 4.0},
    "loadcell_bias": {"bias_n": 3.0},
    "loadcell_gain": {"gain": 1.1},
    "sensor_delay": {"delay_ms": 15.0},
    "payload_mass": {"mass_kg": 0.4},
    "slack": {"slack_mm": 4.0},
    "temperature_drift": {"beta_per_k": -0.015},  # over the session's 25 -> 40 degC warm-up
    # geometry (sim_plant/effects/geometry.py): an insertion 15 mm distal and 4 mm out, a link
    # 10 % longer, 10 % lighter (which no payload can explain), a hinge axis tilted 5 and 2 deg
    "attachment_offset": {"dx_mm": 4.0, "dy_mm": 0.0, "dz_mm": -15.0},
    "link_length": {"scale": 1.1},
    "link_mass": {"scale": 0.9},
    "joint_axis_tilt": {"tilt_a_deg": 5.0, "tilt_b_deg": 2.0},
    "joint_encoder_offset": {"offset_deg": 2.0},
    "backlash": {"play_deg": 2.0},
}
GEOMETRY = ("attachment_offset", "link_length", "link_mass", "joint_axis_tilt",
            "joint_encoder_offset", "backlash")  # fmt: skip
# how close a fitted parameter must be: 10 % of the hidden value, except where the value is a
# deviation from nominal (scales of a link: 10 % of the deviation), a point (5 mm) or a tilt
# (10 % of the tilt's size, per angle)
ABS_TOL: dict[str, float] = {"attachment_offset": 5.0}
DEVIATION = {"link_length": 1.0, "link_mass": 1.0}
VECTOR = {"joint_axis_tilt"}
PAIRS = [("joint_damping", "loadcell_bias"), ("payload_mass", "loadcell_gain")]
# each geometry effect hidden with an effect of the registry that acts on other channels or
# another part (``geometry_pairs``)
GEOMETRY_PAIRS = [
    ("attachment_offset", "joint_friction"),
    ("link_length", "loadcell_bias"),
    ("link_mass", "sensor_delay"),
    ("joint_axis_tilt", "loadcell_gain"),
    ("joint_encoder_offset", "joint_damping"),
    ("backlash", "encoder_offset"),
]

# On elbow1 the extensor (#3) runs over the elbow cylinder along the whole range, so its moment
# arm is the constant radius: route friction F there is joint friction F R, exactly. The two
# flexors share the wrap and their moment arms stay within 16 % of proportional over the range,
# so friction on one is friction on the other with a 3-16 % larger force.
NOT_SEPARABLE: dict[str, set[frozenset[str]]] = {
    "elbow1": {
        frozenset({"routing_friction#3", "joint_friction"}),
        frozenset({"routing_friction#1", "routing_friction#2"}),
    },
}
_SELECTORS = ("joint", "wrap", "body", "point")
CLEARLY_ABOVE_NOISE = 5.0  # held-out χ²/N before from which the plain 80 % can be asked for
LENGTH_ONLY_REL = 0.1  # a point named by its length change: within 10 % of the hidden change


def key(name: str, muscle: int | None, where: dict[str, int] | None = None) -> str:
    k = name if muscle is None else f"{name}#{muscle}"
    for s, v in (where or {}).items():
        k += f"@{s}={v}"
    return k


def _hidden(
    robot: str, name: str, k: int, part_k: int | None = None
) -> tuple[str, int | None, dict[str, float]]:
    """The k-th placement of effect ``name`` on ``robot``: a muscle, or (by ``part_k``, default
    ``k``) a selected part."""
    spec = load_robot(robot)
    params: dict[str, float] = dict(TRUTH[name])
    if REGISTRY[name].per_muscle:
        number = spec.muscle_numbers[k % spec.M]
        if "point" in REGISTRY[name].params:  # the insertion, or every other case the origin
            params["point"] = len(spec.muscles[k % spec.M].points) if k % 2 == 0 else 1
        return name, number, params
    choice = selector_choices(spec, name)
    part_k = k if part_k is None else part_k
    if choice is not None and part_k % 2 == 1:  # every other case on one part, else the default
        sel, values = choice
        params[sel] = values[(part_k // 2) % len(values)]
    return name, None, params


def excluded_with(name: str, robot: str, look_alikes: bool = False) -> list[str]:
    """What a pass that hides ``name`` leaves out of the library with it: the effect, and those
    that give the very same data (``library.EQUIVALENT``, both ways) or are declared not
    separable from it on this robot (``NOT_SEPARABLE``); else the right answer would be those.
    ``look_alikes``: also its declared look-alikes (``library.known_look_alikes``), which a
    recording of the default program may not tell from it, so that no stand-in at the noise is
    left."""
    out = {name}
    for of, eqs in EQUIVALENT.items():
        for eq in eqs:
            if name in (of, eq.name):
                out |= {of, eq.name}
    for pair in NOT_SEPARABLE.get(robot, set()):
        names = {k.split("#")[0].split("@")[0] for k in pair}
        if name in names:
            out |= names
    if look_alikes:  # of the effect and of its equivalents (slack is an encoder offset)
        out |= {n for x in sorted(out) for n in known_look_alikes(x)}
    return sorted(out)


def cases(
    robot: str,
    seeds: int,
    effects: list[str] | None = None,
    exclude_hidden: bool = False,
    exclude_look_alikes: bool = False,
) -> list[dict[str, Any]]:
    """Every effect alone on every seed, no effect, and the pairs. ``exclude_hidden``: the
    pass where each hidden effect is also left out of the library (only effects alone), whose
    right answer is "unexplained" with the gap localised on the right muscle or joint."""
    if exclude_hidden:
        single = [c for c in cases(robot, seeds, effects or list(TRUTH)) if len(c["hidden"]) == 1]
        for c in single:
            c["exclude"] = excluded_with(c["hidden"][0][0], robot, exclude_look_alikes)
        return single
    spec = load_robot(robot)
    out: list[dict[str, Any]] = []
    for seed in range(seeds):
        for i, name in enumerate(effects or list(TRUTH)):
            if REGISTRY[name].twins and robot not in REGISTRY[name].twins:
                continue
            if name == "wrap_radius" and not spec.wraps:
                continue
            out.append(
                {
                    "robot": robot,
                    "seed": 100 + seed,
                    "hidden": [_hidden(robot, name, seed + len(out), seed + i + 1)],
                }
            )
        if effects is None:
            out.append({"robot": robot, "seed": 100 + seed, "hidden": []})
            for a, b in PAIRS:
                hidden = [_hidden(robot, n, seed + k + 1) for k, n in enumerate((a, b))]
                out.append({"robot": robot, "seed": 100 + seed, "hidden": hidden})
    return out


def geometry_pairs(robot: str, seeds: int) -> list[dict[str, Any]]:
    """Each geometry effect with a partner from the registry (``GEOMETRY_PAIRS``), per seed;
    kept apart from ``cases`` so that its placements stay as they were."""
    return [
        {"robot": robot, "seed": 100 + seed,
         "hidden": [_hidden(robot, n, seed + i + k + 1) for k, n in enumerate(pair)]}
        for seed in range(seeds)
        for i, pair in enumerate(GEOMETRY_PAIRS)
    ]  # fmt: skip


def _split(name: str, muscle: int | None, params: dict[str, float]) -> tuple[str, dict[str, float]]:
    """(key with the selector, the fitted parameters alone)."""
    sel = {s: int(v) for s, v in params.items() if s in _SELECTORS and v}
    rest = {p: v for p, v in params.items() if p not in _SELECTORS}
    return key(name, muscle, sel), rest


def hidden_keys(case: dict[str, Any]) -> list[str]:
    """The case's hidden effects as candidate keys (as its result names them)."""
    return [_split(n, m, p)[0] for n, m, p in case["hidden"]]


def _close(params: dict[str, float], got: dict[str, float], where: str) -> str | None:
    effect = where.split("#")[0].split("@")[0]
    size = max(abs(v) for v in params.values()) if params else 0.0
    for p, v in params.items():
        g = got.get(p)
        if effect in ABS_TOL:
            tol = ABS_TOL[effect]
        elif effect in DEVIATION:
            tol = 0.1 * abs(v - DEVIATION[effect])
        elif effect in VECTOR:
            tol = 0.1 * size
        else:
            tol = 0.1 * abs(v)
        if g is None or abs(g - v) > tol:
            return f"{where}.{p} = {g} (hidden {v})"
    return None


def _as_equivalent(
    name: str, muscle: int | None, params: dict[str, float], named: dict[str, dict[str, float]]
) -> str | None:
    """The named candidate that is an exact equivalent of a hidden effect, if its value fits."""
    for of, eqs in EQUIVALENT.items():
        for eq in eqs:
            k = key(of, muscle)
            if eq.name == name and k in named:
                got = {eq.param: eq.factor * named[k][eq.of]}
                return k if _close(params, got, k) is None else None
    return None


def length_changes_mm(
    spec: RobotSpec, muscle: int, moves: list[dict[str, float]], theta_rad: np.ndarray
) -> list[np.ndarray]:
    """(N,) change of muscle ``muscle``'s true (wrapped) route length [mm] that each moved point
    of ``moves`` (dx/dy/dz_mm and its ``point``) makes at postures ``theta_rad`` (N, D)."""
    i = spec.muscle_index(muscle)
    before = RouteProbe(spec).route_lengths_mm(theta_rad)[:, i]
    out = []
    for params in moves:
        moved = make_effect("attachment_offset", muscle=muscle, **params).on_spec(spec)
        out.append(np.asarray(RouteProbe(moved).route_lengths_mm(theta_rad)[:, i] - before))
    return out


def _length_close(
    case: dict[str, Any], muscle: int, hidden: dict[str, float], got: dict[str, float],
    theta_rad: np.ndarray,
) -> str | None:  # fmt: skip
    """None where the named point changes its muscle's length as the hidden one does, within
    ``LENGTH_ONLY_REL`` of the hidden change's size at every posture; else why not."""
    named = {**got, "point": hidden.get("point", 0)}
    want, have = length_changes_mm(load_robot(case["robot"]), muscle, [hidden, named], theta_rad)
    worst = float(np.max(np.abs(have - want)))
    tol = LENGTH_ONLY_REL * float(np.max(np.abs(want)))
    if worst > tol:
        return (f"attachment_offset#{muscle}: length change off by up to {worst:.2f} mm "
                f"(allowed {tol:.2f})")  # fmt: skip
    return None


def judge(
    case: dict[str, Any], doc: dict[str, Any], theta_rad: np.ndarray | None = None
) -> tuple[bool, str]:
    """(identified, why). ``theta_rad``: the recorded postures (N, D), over which a point named
    by its length change only is judged; without them such a point is judged as any other (the
    wire may leave its wrap outside the recorded range, where the two moves differ)."""
    named = {key(e["name"], e.get("muscle"), e.get("where")): e["params"] for e in doc["effects"]}
    length_only = {key(e["name"], e.get("muscle"), e.get("where")) for e in doc["effects"]
                   if e.get("identified") == "length change only"}  # fmt: skip
    if not case["hidden"]:
        return doc["verdict"] == "none", f"verdict {doc['verdict']}"
    if len(named) != len(case["hidden"]):
        return False, f"named {sorted(named)}"
    classes = NOT_SEPARABLE.get(case["robot"], set())
    notes = []
    for name, muscle, hidden_params in case["hidden"]:
        k, params = _split(name, muscle, hidden_params)
        if k in named:
            bad = _close(params, named[k], k)
            if bad and k in length_only and muscle is not None and theta_rad is not None:
                bad = _length_close(case, muscle, hidden_params, named[k], theta_rad)
                if bad is None:
                    notes.append(f"{k} named by the length change it makes (the point itself "
                                 "is not identifiable on this recording)")  # fmt: skip
            if bad:
                return False, bad
            continue
        eq = _as_equivalent(name, muscle, params, named)
        if eq is not None:
            notes.append(f"{k} named as its equivalent {eq}")
            continue
        alt = [n for n in named if frozenset({k, n}) in classes]
        if not alt:
            return False, f"named {sorted(named)}"
        notes.append(f"{k} named as {alt[0]} (not separable)")
    return True, "; ".join(notes)


def truth_as_look_alike(case: dict[str, Any], doc: dict[str, Any]) -> list[str]:
    """The hidden effects the report lists as a look-alike of one it took (a tie, at the floor,
    exact): a miss of this kind is a recording that cannot tell the two apart, said as such."""
    alikes = {x["alike"] for x in doc.get("look_alikes", [])}
    return [k for k in hidden_keys(case) if k in alikes]


def gap_closed(before: float, after: float, truth: float) -> dict[str, Any]:
    """The issue's 'back near the floor and ≥ 80 % smaller', judged as the module doc says.

    ``truth`` is the held-out χ²/N of the hidden effects themselves: the floor this data allows
    (1 up to the error of the σ estimate, a few %), so the excess is measured from it.
    """
    drop = 1.0 - after / before
    excess_drop = (before - after) / max(before - truth, 1e-9)
    clear = before >= CLEARLY_ABOVE_NOISE
    return {
        "held_truth": truth,
        "drop": drop,
        "excess_drop": excess_drop,
        "clearly_above_noise": clear,
        "at_floor": after <= 1.5,
        "closed": after <= 1.5 and (drop >= 0.8 if clear else excess_drop >= 0.8),
    }


def truth_held_chi2n(
    spec: RobotSpec, m: Measured, doc: dict[str, Any], case: dict[str, Any]
) -> float:
    """Held-out χ²/N of the hidden effects at their hidden values, scored as ``find`` scores."""
    sigma = np.array([doc["sigma"][c] for c in m.channels(spec)])
    engine = TwinEngine(spec, m, sigma, doc["split"]["train"], doc["split"]["held_out"])
    cands, params = [], {}
    for name, muscle, p in case["hidden"]:
        where = {s: int(v) for s, v in p.items() if s in _SELECTORS and v}
        sel, at = next(iter(where.items())) if where else (None, None)
        c = Candidate(name, muscle, sel, at)
        cands.append(c)
        params[c.key] = {k: v for k, v in p.items() if k not in _SELECTORS}
    return engine.held_chi2n(tuple(cands), params)


def screen_ranks(case: dict[str, Any], doc: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Where each hidden effect (or its exact equivalent) stood in the first round's screen."""
    rows = {r["candidate"]: r for r in doc.get("screening", []) if r["round"] == 0}
    out = {}
    for name, muscle, p in case["hidden"]:
        k = _split(name, muscle, p)[0]
        alt = [key(of, muscle) for of, eqs in EQUIVALENT.items() for eq in eqs if eq.name == name]
        r = rows.get(k) or next((rows[a] for a in alt if a in rows), None)
        if r is not None:
            out[k] = {"as": r["candidate"], "rank": r["rank"], "of_best": r["of_best"],
                      "fitted": r["fitted"]}  # fmt: skip
    return out


def placement(spec: RobotSpec, case: dict[str, Any], doc: dict[str, Any]) -> dict[str, Any]:
    """Whether the gap the report localises (the nominal twin's, held out: a partial correction
    moves what is left) sits on the hidden effect's muscle or joint; None where the effect has
    no single place (every joint, every channel)."""
    name, muscle, p = case["hidden"][0]
    left = doc["remaining"]["before"]
    if muscle is not None:
        want: dict[str, int] = {"muscle": muscle}
        got = {"muscle": left["worst_muscle"]}
    elif p.get("joint"):
        want, got = {"joint": int(p["joint"])}, {"joint": left["worst_joint"]}
    elif spec.D == 1 and "joint" in REGISTRY[name].params:
        want, got = {"joint": 1}, {"joint": left["worst_joint"]}
    else:
        return {"right_place": None, "gap_channel": left["channel"]}
    return {"right_place": want == got, "want": want, "got": got, "gap_channel": left["channel"]}


def excluded_outcome(
    case: dict[str, Any], doc: dict[str, Any]
) -> tuple[str, dict[str, Any] | None]:
    """How the pass that hid and excluded an effect answered: ``unexplained`` (the target),
    ``look_alike`` ("effects" at the floor with the hidden effect named in ``look_alikes`` as a
    look-alike of what was taken: the data cannot tell them apart, and the report says so),
    ``miss`` ("effects" without that), ``effects_above_floor`` (never allowed), ``none``."""
    if doc["verdict"] != "effects":
        return doc["verdict"], None
    if doc["held_out_gap_after"] > doc.get("verdict_floor", Rules().verdict_floor):
        return "effects_above_floor", None
    hidden = {n for n, _m, _p in case["hidden"]} | set(case.get("exclude", ()))
    for la in doc.get("look_alikes", []):
        if la["alike"].split("#")[0].split("@")[0] in hidden:
            return "look_alike", la
    return "miss", None


def run_case(case: dict[str, Any]) -> dict[str, Any]:
    spec = load_robot(case["robot"])
    effects = [make_effect(n, **({"muscle": m} if m else {}), **p) for n, m, p in case["hidden"]]
    t0 = time.perf_counter()
    m = record(spec, effects, case["seed"])
    t1 = time.perf_counter()
    doc = find(spec, m, exclude=tuple(case.get("exclude", ())))
    if case.get("exclude"):
        before, after = doc["held_out_gap_before"], doc["held_out_gap_after"]
        outcome, alike = excluded_outcome(case, doc)
        return {
            "robot": case["robot"], "seed": case["seed"], "excluded": case["exclude"],
            "hidden": hidden_keys(case),
            "verdict": doc["verdict"], "outcome": outcome, "look_alike": alike,
            "identified": outcome in ("unexplained", "look_alike"),
            "false_effects": outcome == "effects_above_floor",
            "partial": [key(e["name"], e.get("muscle"), e.get("where")) for e in doc["partial"]],
            "named": [(key(e["name"], e.get("muscle"), e.get("where")), e["params"])
                      for e in doc["effects"]],
            "look_alikes": [(x["taken"], x["alike"], x["kind"]) for x in doc["look_alikes"]],
            "trials": [(t["round"], t["candidate"], t["held_out_chi2n"], t["rejected_because"])
                       for t in doc["trials"]],
            **placement(spec, case, doc), "remaining": doc["remaining"]["line"],
            "note": doc["remaining"]["line"], "held_before": before, "held_after": after,
            "closed": False, "at_floor": after <= 1.5, "drop": 1 - after / before,
            "clearly_above_noise": before >= CLEARLY_ABOVE_NOISE, "find_s": doc["seconds"],
            "record_s": t1 - t0, "cpu_find_s": doc.get("cpu_seconds"),
            "full_fits": len(doc["fit_log"]), "evaluations": doc["evaluations"],
        }  # fmt: skip
    ok, why = judge(case, doc, m.theta_rad[:: max(1, m.n_frames // 400)])
    before, after = doc["held_out_gap_before"], doc["held_out_gap_after"]
    truth = truth_held_chi2n(spec, m, doc, case) if case["hidden"] else before
    return {
        "robot": case["robot"], "hidden": hidden_keys(case),
        "seed": case["seed"], "verdict": doc["verdict"],
        "named": [(key(e["name"], e.get("muscle"), e.get("where")), e["params"])
                  for e in doc["effects"]],
        "identified": ok, "note": why, "held_before": before, "held_after": after,
        **gap_closed(before, after, truth), "find_s": doc["seconds"], "record_s": t1 - t0,
        "cpu_find_s": doc.get("cpu_seconds"), "screen_rank": screen_ranks(case, doc),
        "truth_as_look_alike": truth_as_look_alike(case, doc),
        "full_fits": len(doc["fit_log"]), "evaluations": doc["evaluations"],
    }  # fmt: skip
