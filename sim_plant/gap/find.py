"""``rmae gap find``: where the nominal twin and measured data disagree, which effect closes the
gap, and the corrected model. It is told nothing about how the data was made."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from schemas.robot import RobotSpec
from sim_plant.effects import REGISTRY
from sim_plant.effects.thermal import TEMPERATURE
from sim_plant.gap import report as rep
from sim_plant.gap.data import Measured
from sim_plant.gap.engine import EngineConfig, TwinEngine, replay
from sim_plant.gap.library import (
    declared_alike,
    known_look_alikes,
    library,
    needs_missing_input,
    route_friction_as_joint_friction,
    separating_program,
    separation,
)
from sim_plant.gap.remaining import remaining
from sim_plant.gap.select import Candidate, Rules, Selection, greedy
from sim_plant.gap.stats import (
    GapDataError,
    chi2n,
    localise,
    noise_floor,
    rest_mask,
    rest_pairs,
    rmse,
    sigma_at_rest,
)


def split(n_traj: int) -> tuple[list[int], list[int]]:
    """Whole trajectories: every third one is held out (at least one of each)."""
    if n_traj < 2:
        raise GapDataError(f"need at least 2 trajectories for a held-out split, got {n_traj}")
    held = [k for k in range(n_traj) if k % 3 == 2] or [n_traj - 1]
    return [k for k in range(n_traj) if k not in held], held


def noise_sigma(
    m: Measured, nominal_pred: dict[int, np.ndarray], settle_frames: int
) -> tuple[np.ndarray, int]:
    """Per-channel noise σ from the rest frames of the nominal twin's residual, and how many
    frame pairs it comes from.

    The robot still moves a little while the commands rest (the stiffness loop is a force loop:
    the arm settles for a while after each move, more so with an unmodelled load); in the raw data
    that motion passed for noise and made σ 10-30 % too large, so the noise floor sat at χ²/N ≈
    0.8 and every gap looked smaller. The nominal twin settles the same way, so the residual's
    frame-to-frame differences at rest hold the noise and little else. Falls back to the raw data
    when too few rest frames lie outside the replay's first settling.
    """
    mask = rest_mask(m.l_ref_mm)
    scored = np.zeros_like(mask)
    res = np.zeros_like(m.values())
    for k, (s, e) in enumerate(m.bounds()):
        res[s:e] = nominal_pred[k] - m.values()[s:e]
        scored[s + min(settle_frames, (e - s) // 2) : e] = True
    try:
        return sigma_at_rest(res, mask & scored), rest_pairs(mask & scored)
    except GapDataError:
        return sigma_at_rest(m.values(), mask), rest_pairs(mask)


def _add_route_equivalents(
    spec: RobotSpec, effects: list[dict[str, Any]], theta: np.ndarray
) -> None:
    for e in effects:
        if e["name"] == "routing_friction" and e.get("muscle") is not None:
            eq = route_friction_as_joint_friction(
                spec, e["muscle"], e["params"]["friction_n"], theta
            )
            if eq is not None:
                e.setdefault("equivalent", []).append(eq)


def _stack(
    engine: TwinEngine, pred: dict[int, np.ndarray], trajs: list[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Scored frames of ``trajs``: raw residual, measured values (both (N, C))."""
    res, meas = [], []
    for k in trajs:
        s, _ = engine.m.bounds()[k]
        sl = engine.scored(k)
        res.append(pred[k][sl.start - s :] - engine.Y[sl])
        meas.append(engine.Y[sl])
    return np.vstack(res), np.vstack(meas)


def find(
    spec: RobotSpec,
    m: Measured,
    out_dir: str | Path | None = None,
    rules: Rules | None = None,
    config: EngineConfig | None = None,
    exclude: tuple[str, ...] = (),
    only: tuple[str, ...] | None = None,
    rmae_check: bool = False,
) -> dict[str, Any]:
    """Run the whole workflow; write report.json, model.json and report.md into ``out_dir``.

    ``only``/``exclude`` narrow the candidate library by effect name (default: all of it).
    ``rmae_check`` adds the RMAE comparison of ``sim_plant.gap.useful`` (a few CPU minutes).
    """
    t0, c0 = time.perf_counter(), time.process_time()
    if m.l_ref_mm.shape[1] != spec.M or m.theta_rad.shape[1] != spec.D:
        raise GapDataError(f"measured data shapes do not match robot {spec.name}")
    train, held = split(len(m.starts))
    everything = train + held
    nominal_pred = replay(spec, [], m, sorted(everything))
    sigma, pairs = noise_sigma(m, nominal_pred, (config or EngineConfig()).settle_frames)
    engine = TwinEngine(spec, m, sigma, train, held, config)
    rules = rules or Rules()
    own = noise_floor(pairs, len(sigma), rules.floor_z) if rules.floor_from_noise else None
    if own is not None:  # tighter where this recording knows its σ better
        rules = replace(rules, verdict_floor=min(rules.verdict_floor, own))
    inputs = {TEMPERATURE} if m.temperature_c is not None else set()
    cands = [c for c in library(spec, exclude, inputs) if only is None or c.effect in only]
    # said in the report: a user without the channel learns what the data cannot test
    not_tried = sorted(
        {n for n in REGISTRY if needs_missing_input(n, inputs) and (only is None or n in only)}
    )
    if not cands:
        why = f"; {not_tried} need a temperature channel" if not_tried else ""
        raise GapDataError(f"no candidate effects left (only={only}, exclude={exclude}){why}")
    sel = greedy(engine, cands, rules, related=declared_alike)
    final_pred = engine.predict(sel.final.candidates, sel.final.params, everything)
    r0, meas = _stack(engine, nominal_pred, everything)
    r1, _ = _stack(engine, final_pred, everything)
    channels = m.channels(spec)
    left = _remaining(spec, engine, final_pred, nominal_pred, sel, channels, rules)
    effects = rep.effect_entries(sel.final.candidates, sel.final.params, sel.final.ci)
    _add_route_equivalents(spec, effects, m.theta_rad[:: max(1, m.n_frames // 400)])
    _mark_length_only(sel, effects)
    if sel.verdict != "effects":
        # a model that does not fit leaves a residual correlated in time: its intervals, taken
        # from the training residual as if the frames were independent, are widened by √τ
        widen = float(np.sqrt(max(1.0, left["autocorrelation_time"])))
        for e in effects:
            e["ci"] = {k: None if v is None else v * widen for k, v in e["ci"].items()}
            e["ci_note"] = (f"misfit model: widened by {widen:.3g} (sqrt of the residual's "
                            "autocorrelation time); the model does not fit, so the interval "
                            "is a lower bound on the uncertainty")  # fmt: skip
    elapsed = time.perf_counter() - t0
    doc: dict[str, Any] = {
        "robot": spec.name,
        "verdict": sel.verdict,
        # named effects only when they close the gap; otherwise the best partial correction
        "effects": effects if sel.verdict == "effects" else [],
        "partial": effects if sel.verdict != "effects" else [],
        "remaining": left,
        "gap_before": dict(zip(channels, map(float, chi2n(r0, sigma)), strict=True)),
        "gap_after": dict(zip(channels, map(float, chi2n(r1, sigma)), strict=True)),
        "held_out_gap_before": sel.baseline.held_chi2n,
        "held_out_gap_after": sel.final.held_chi2n,
        "rmse_before": dict(zip(channels, map(float, rmse(r0)), strict=True)),
        "rmse_after": dict(zip(channels, map(float, rmse(r1)), strict=True)),
        "sigma": dict(zip(channels, map(float, sigma), strict=True)),
        "localisation": localise(
            r0, sigma, channels, meas[:, : spec.D], meas[:, spec.D : spec.D + spec.M]
        ),  # fmt: skip
        "localisation_after": localise(
            r1, sigma, channels, meas[:, : spec.D], meas[:, spec.D : spec.D + spec.M]
        ),  # fmt: skip
        "not_separable": {k: v for k, v in sel.ties.items() if v},
        "look_alikes": _look_alikes(sel, effects, exclude),
        "pruned": sel.pruned,
        "swapped": [{"taken": a, "now": b} for a, b in sel.swapped],
        "merged": [
            {"taken": pair.split("+"), "now": one, "held_out_chi2n": [h_pair, h_one]}
            for pair, one, h_pair, h_one in sel.merged
        ],  # fmt: skip
        "excluded": sorted(exclude),
        "verdict_floor": rules.verdict_floor,
        "sigma_rest_pairs": pairs,
        "noise_floor_own": own,  # None: the floor was set (``--floor``)
        "not_tried": {n: "the recording has no temperature channel" for n in not_tried},
        "trials": _trials(sel),
        "screening": _screening(sel),
        "split": {"train": train, "held_out": held},
        "evaluations": engine.evaluations,
        "fit_log": [{"fit": a, "evaluations": b, "seconds": c} for a, b, c in engine.log],
        "seconds": elapsed,
        "cpu_seconds": time.process_time() - c0,
    }
    if rmae_check and sel.final.candidates:
        from sim_plant.gap.engine import build_effects
        from sim_plant.gap.useful import rmae_check as check

        doc["rmae_check"] = check(spec, build_effects(sel.final.candidates, sel.final.params), m)
    if out_dir is not None:
        _write(Path(out_dir), spec, doc, sel, channels, engine, nominal_pred, final_pred)
    return doc


def _remaining(spec: RobotSpec, engine: TwinEngine, final_pred: dict[int, np.ndarray],
               nominal_pred: dict[int, np.ndarray], sel: Selection, channels: list[str],
               rules: Rules) -> dict[str, Any]:  # fmt: skip
    """The held-out gap the final model leaves, where it lives, where the nominal twin's gap
    lived (a partial correction can move what is left onto other channels: the cause is where
    the nominal twin disagreed most), and the best rejected try."""

    def held(pred: dict[int, np.ndarray]) -> tuple[list[np.ndarray], list[np.ndarray]]:
        res, theta = [], []
        for k in engine.held:
            s, _ = engine.m.bounds()[k]
            sl = engine.scored(k)
            res.append(pred[k][sl.start - s :] - engine.Y[sl])
            theta.append(engine.Y[sl][:, : spec.D])
        return res, theta

    def where(pred: dict[int, np.ndarray], chi2n: float) -> dict[str, Any]:
        res, theta = held(pred)
        meas = np.vstack([engine.Y[engine.scored(k)] for k in engine.held])
        return remaining(spec, res, engine.sigma, channels, theta, engine.m.period_s, chi2n,
                         rules.verdict_floor, meas)  # fmt: skip

    left = where(final_pred, sel.final.held_chi2n)
    first = where(nominal_pred, sel.baseline.held_chi2n) if sel.final.candidates else left
    keys = ("channel", "muscle", "joint", "joint_name", "worst_muscle", "worst_joint",
            "worst_joint_name", "worst_posture", "posture_joint", "band")  # fmt: skip
    left["before"] = {k: first[k] for k in keys if k in first}
    if sel.final.candidates and left["above_floor"]:
        b = left["before"]
        part = f"muscle #{b['muscle']}" if "muscle" in b else f"joint {b['joint_name']}"
        left["line"] += f" Before any correction it was mostly in {b['channel']} ({part})."
    taken = {t.candidate.key for t in sel.trials if t.passed}
    rejected = [t for t in sel.trials if not t.passed and t.candidate.key not in taken]
    if rejected and sel.verdict != "effects":
        best = min(rejected, key=lambda t: t.fit.held_chi2n)
        left["best_rejected"] = {
            "candidate": best.candidate.key, "held_out_chi2n": best.fit.held_chi2n,
            "params": best.fit.params.get(best.candidate.key, {}), "why": best.reasons,
        }  # fmt: skip
    return left


def _mark_length_only(sel: Selection, effects: list[dict[str, Any]]) -> None:
    """A moved route point that ties with an encoder offset of its muscle changes only the
    muscle's length by a constant here (a wire on its wrap over the whole range): the data fixes
    that constant, not the point; its components are one of a family of moves that make it,
    and their intervals, from the local Jacobian, do not show that."""
    for c, e in zip(sel.final.candidates, effects, strict=True):
        if c.effect != "attachment_offset":
            continue
        offsets = [k for k in sel.ties.get(c.key, []) if k == f"encoder_offset#{c.muscle}"]
        if offsets:
            e["identified"] = "length change only"
            e["ci_note"] = (f"ties with {offsets[0]}: the data sees only the constant length "
                            "change this move makes, and other moves of the point make the "
                            "same; measure the point on the robot")  # fmt: skip


def _effect_of(key: str) -> str:
    return key.split("#")[0].split("@")[0]


def _look_alikes(
    sel: Selection, effects: list[dict[str, Any]], exclude: tuple[str, ...]
) -> list[dict[str, Any]]:
    """What fits as well as the effects taken, each named with what data would separate the two
    and the recording that aims at it (``program``; None where no recording of this kind can):

    - ``tie``: a candidate within ``Rules.tie_rel`` of the taken one, held out;
    - ``at_floor``: a candidate that also brings the held-out gap to the verdict's floor
      (``select.at_noise``) (the taken one is preferred by its lower held-out χ²/N, but the verdict
      would have taken either);
    - ``two_for_one``: two effects that together fit as well as the one taken in their place
      (``select.two_for_one``; ``alike`` is "A+B");
    - ``exact``: an effect that gives the very same sensor data (encoder offset and slack);
    - ``excluded``: a known look-alike of the taken effect (``library.SEPARATE_BY``,
      ``EQUIVALENT``) that ``--exclude`` left out, so the data was never asked about it.
    """
    held = {t.candidate.key: t.fit.held_chi2n for t in sel.trials}
    out: list[dict[str, Any]] = []

    def entry(taken: str, alike: str, kind: str, **extra: Any) -> dict[str, Any]:
        a, b = _effect_of(taken), _effect_of(alike)
        return {"taken": taken, "alike": alike, "kind": kind, **extra,
                "separate_by": separation(a, b), "program": separating_program(a, b)}  # fmt: skip

    for kind, groups in (("tie", sel.ties), ("at_floor", sel.alikes)):
        for best, others in groups.items():
            for other in others:
                out.append(entry(best, other, kind, held_out_chi2n=[held[best], held[other]]))
    for pair, one, h_pair, h_one in sel.merged:  # the pair fits as well: said, with a program
        a, b = _effect_of(one), _effect_of(pair.split("+")[0])
        out.append({"taken": one, "alike": pair, "kind": "two_for_one",
                    "held_out_chi2n": [h_one, h_pair], "separate_by": separation(a, b),
                    "program": separating_program(a, b)})  # fmt: skip
    for e in effects:
        for q in e.get("equivalent", []):
            if q["name"] != e["name"]:
                out.append(entry(e["name"], q["name"], "exact", exact=True))
    for e in effects:
        for other in known_look_alikes(e["name"]):
            if other in exclude and not any(
                x["alike"] == other and _effect_of(x["taken"]) == e["name"] for x in out
            ):
                out.append(entry(e["name"], other, "excluded", fitted=False))
    return out


def _trials(sel: Selection) -> list[dict[str, Any]]:
    return [
        {"round": t.round, "candidate": t.candidate.key, "screen_chi2": t.screen_chi2,
         "held_out_chi2n": t.fit.held_chi2n, "bic": t.fit.bic,
         "params": t.fit.params.get(t.candidate.key, {}), "rejected_because": t.reasons,
         "replaced": t.dropped}
        for t in sel.trials
    ]  # fmt: skip


def _outcome(sel: Selection, k: int, key: str) -> str:
    trial = next(t for t in sel.trials if t.round == k and t.candidate.key == key)
    if k < len(sel.accepted) and sel.accepted[k] == key:
        return "accepted"
    return "rejected: " + "; ".join(trial.reasons) if trial.reasons else "passed, not the best"


def _screening(sel: Selection) -> list[dict[str, Any]]:
    """Every candidate of every round's screen: its score, and why it was or was not fitted."""
    return [
        {"round": r.round, "rank": r.rank, "candidate": r.candidate.key,
         "screen_chi2": r.screened.chi2, "screened_drop": r.drop, "of_best": r.of_best,
         "estimate": r.screened.estimate, "replays": r.screened.replays, "fitted": r.fitted,
         "why": r.why if not r.fitted else f"{r.why}; {_outcome(sel, r.round, r.candidate.key)}"}
        for rows in sel.screens for r in rows
    ]  # fmt: skip


_VELOCITY_EFFECTS = {"joint_damping", "joint_friction", "sensor_delay"}
_SLIDING_EFFECTS = {"routing_friction", "capstan_friction"}


def _signature_axes(
    spec: RobotSpec, c: Candidate, Y: np.ndarray, period_s: float
) -> tuple[np.ndarray, int, str]:
    """What to plot an effect's residual against: a muscle's tension against its sliding speed
    (route friction), against its length (hysteresis and elastic loops, loadcell errors), its
    length against the joint angle (encoder), the joint angle against its velocity (damping, dry
    friction, delay), else against posture."""
    D, M = spec.D, spec.M
    j = c.at - 1 if c.selector == "joint" and c.at else int(np.argmax(np.std(Y[:, :D], axis=0)))
    q_name = f"theta_{spec.joint_names[j]}"
    if c.muscle is not None:
        i = spec.muscle_index(c.muscle)
        if c.effect == "encoder_offset":
            return Y[:, j], D + M + i, f"{q_name} [rad]"
        if c.effect in _SLIDING_EFFECTS:  # the tension flips with the wire's sliding direction
            return np.gradient(Y[:, D + M + i], period_s), D + i, f"dl_{c.muscle}/dt [mm/s]"
        return Y[:, D + M + i], D + i, f"l_{c.muscle} [mm]"
    if c.effect in _VELOCITY_EFFECTS:
        return np.gradient(Y[:, j], period_s), j, f"d{q_name}/dt [rad/s]"
    return Y[:, j], j, f"{q_name} [rad]"


def _write(out: Path, spec: RobotSpec, doc: dict[str, Any], sel: Selection, channels: list[str],
           engine: TwinEngine, nominal_pred: dict[int, np.ndarray],
           final_pred: dict[int, np.ndarray]) -> None:  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    rep.write_json(out / "report.json", doc)
    rep.write_json(
        out / "model.json", rep.model_document(spec, doc["effects"] or doc["partial"], sel.partial)
    )
    plots = ["gap_per_channel.png"]
    rep._bar_plot(out / plots[0], channels, doc["gap_before"], doc["gap_after"])
    k = engine.held[0]
    s, e = engine.m.bounds()[k]
    Y = engine.Y[s:e]
    for c in sel.final.candidates:
        name = f"signature_{c.key.replace('#', '_m').replace('@', '_').replace('=', '')}.png"
        if c.effect == "temperature_drift" and engine.m.temperature_c is not None:
            # a drift over the session: every trajectory, against the recorded temperature
            order = sorted(nominal_pred)
            col = max(range(len(channels)), key=lambda i: doc["gap_before"][channels[i]])
            nom, fix = (
                np.vstack([p[t] for t in order])[:, col] for p in (nominal_pred, final_pred)
            )
            rep.signature_plot(out / name, f"{c.key} over the whole recording",
                               engine.m.temperature_c, engine.Y[:, col], nom, fix,
                               "temperature [degC]", channels[col])  # fmt: skip
            plots.append(name)
            continue
        x, col, xl = _signature_axes(spec, c, Y, engine.m.period_s)
        title = f"{c.key} on held-out trajectory {k}"
        rep.signature_plot(out / name, title, x, Y[:, col], nominal_pred[k][:, col],
                           final_pred[k][:, col], xl, channels[col])  # fmt: skip
        plots.append(name)
    (out / "report.md").write_text(rep.markdown(doc, sel, channels, plots, doc["seconds"]))
