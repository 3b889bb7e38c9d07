"""What ``rmae gap find`` writes: report.json, model.json and report.md with its plots."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from schemas.robot import RobotSpec
from sim_plant.effects import REGISTRY, effect_class, make_effect
from sim_plant.gap import library as lib
from sim_plant.gap.select import Candidate, Selection

MODEL_KIND = "rmae.twin_model"


def _floor_source(doc: dict[str, Any]) -> str:
    """Where the verdict's floor came from, for report.md's gap line."""
    pairs, own = doc.get("sigma_rest_pairs"), doc.get("noise_floor_own")
    if not pairs:
        return ""
    if own is None:
        return f", as set (σ from {pairs} frame pairs at rest)"
    if own > doc["verdict_floor"]:
        return (f" (σ from {pairs} frame pairs at rest would allow {own:.3g}; the floor is "
                "never looser than the default)")  # fmt: skip
    return f" (the error of σ from {pairs} frame pairs at rest)"


def effect_entries(
    cands: tuple[Candidate, ...],
    params: dict[str, dict[str, float]],
    ci: dict[str, dict[str, float]] | None = None,
) -> list[dict[str, Any]]:
    out = []
    for c in cands:
        e: dict[str, Any] = {"name": c.effect, "params": dict(params[c.key])}
        if c.muscle is not None:
            e["muscle"] = c.muscle
        if c.where:
            e["where"] = dict(c.where)
        same = lib.equivalents(c.effect, params[c.key])
        if same:
            e["equivalent"] = same
        if ci is not None:
            e["ci"] = {k: _finite(v) for k, v in ci[c.key].items()}
        out.append(e)
    return out


def _finite(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def model_document(
    spec: RobotSpec, effects: list[dict[str, Any]], partial: bool = False
) -> dict[str, Any]:
    """The robot plus identified effects (``sim_plant.gap.model_file.load_model``).

    Effects that correct the robot's geometry (``Effect.geometry``: attachment points, link
    lengths and masses, joint axes) are applied to ``robot`` itself, so that everything that reads
    the description (the geometric model RMAE is trained from) gets the corrected geometry; they
    are listed under ``geometry_applied`` and not again under ``effects``. ``partial`` marks a
    correction that leaves a gap above the noise floor.
    """
    entries = [{"name": e["name"], "muscle": e.get("muscle"),
                "params": {**e["params"], **e.get("where", {})}} for e in effects]  # fmt: skip
    geo = [e for e in entries if effect_class(e["name"]).geometry]
    corrected = spec
    for e in geo:
        kw = dict(e["params"])
        if e["muscle"] is not None:
            kw["muscle"] = e["muscle"]
        corrected = make_effect(e["name"], **kw).on_spec(corrected)
    doc: dict[str, Any] = {
        "kind": MODEL_KIND,
        "robot": json.loads(corrected.model_dump_json()),
        "effects": [e for e in entries if e not in geo],
    }
    if geo:
        doc["geometry_applied"] = geo
    if partial:
        doc["partial"] = True
    return doc


def _on(entry: dict[str, Any]) -> str:
    """Where an effect sits, for the report table: its muscle and/or selected part."""
    parts = [f"muscle {entry['muscle']}"] if entry.get("muscle") is not None else []
    parts += [f"{k} {v}" for k, v in entry.get("where", {}).items()]
    return ", ".join(parts) or "all"


def _on_equivalent(entry: dict[str, Any], same: dict[str, Any]) -> str:
    """Where an equivalent effect sits: its own part, else the entry's muscle if it has one."""
    if "where" in same:
        return _on({"where": same["where"]})
    return _on(entry) if REGISTRY[same["name"]].per_muscle else "all"


def write_json(path: Path, doc: dict[str, Any]) -> None:
    path.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")


def _bar_plot(
    path: Path, channels: list[str], before: dict[str, float], after: dict[str, float]
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(channels))
    fig, ax = plt.subplots(figsize=(max(5, 0.6 * len(channels)), 3.2))
    ax.bar(x - 0.2, [before[c] for c in channels], 0.4, label="nominal twin")
    ax.bar(x + 0.2, [after[c] for c in channels], 0.4, label="corrected twin")
    ax.axhline(1.0, color="k", lw=0.8, ls="--", label="noise floor")
    ax.set_yscale("log")
    ax.set_xticks(x, channels, rotation=45, ha="right")
    ax.set_ylabel("chi2/N (held-out + training)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def signature_plot(
    path: Path,
    title: str,
    x: np.ndarray,
    y_meas: np.ndarray,
    y_nom: np.ndarray,
    y_fix: np.ndarray,
    xlabel: str,
    ylabel: str,
) -> None:
    """Measured vs nominal vs corrected: residual against the effect's signature variable."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    axes[0].plot(x, y_meas, ".", ms=1.5, color="0.5", label="measured")
    axes[0].plot(x, y_nom, ".", ms=1.0, color="C0", label="nominal")
    axes[0].plot(x, y_fix, ".", ms=1.0, color="C1", label="corrected")
    axes[0].set_xlabel(xlabel)
    axes[0].set_ylabel(ylabel)
    axes[0].legend(fontsize=7, markerscale=6)
    axes[1].plot(x, y_meas - y_nom, ".", ms=1.5, color="C0", label="measured - nominal")
    axes[1].plot(x, y_meas - y_fix, ".", ms=1.5, color="C1", label="measured - corrected")
    axes[1].set_xlabel(xlabel)
    axes[1].set_ylabel(f"residual of {ylabel}")
    axes[1].legend(fontsize=7, markerscale=6)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(
    doc: dict[str, Any], sel: Selection, channels: list[str], plots: list[str], timing_s: float
) -> str:
    lines = [f"# Gap report: {doc['robot']}", "", f"Verdict: **{doc['verdict']}**", ""]
    left = doc.get("remaining")
    if left is not None:
        lines += [left["line"], ""]
    shown = doc["effects"] or doc.get("partial", [])
    if doc.get("partial"):
        lines += ["Partial correction (it lowers the gap but leaves it above the noise floor: "
                  "the cause is not in the library, or not only there):", ""]  # fmt: skip
    if shown:
        lines += ["| effect | on | parameter | value | 95 % CI (±) |", "|---|---|---|---|---|"]
        for e in shown:
            for k, v in e["params"].items():
                ci = e["ci"].get(k)
                ci_s = "inf" if ci is None else f"{ci:.3g}"
                lines.append(f"| {e['name']} | {_on(e)} | {k} | {v:.4g} | {ci_s} |")
        lines.append("")
        notes = {e["ci_note"] for e in shown if "ci_note" in e}
        lines += [f"Confidence intervals: {n}.\n" for n in notes]
        for e in shown:
            for q in e.get("equivalent", []):
                vals = ", ".join(f"{k} = {v:.4g}" for k, v in q["params"].items())
                on = _on_equivalent(e, q)
                lines += [f"{e['name']} on {_on(e)} gives the same sensor data as {q['name']} "
                          f"on {on} ({vals}): this data cannot tell them apart.", ""]  # fmt: skip
    lines += [
        f"Held-out chi2/N: {doc['held_out_gap_before']:.3g} (nominal) -> "
        f"{doc['held_out_gap_after']:.3g} (corrected); noise floor 1, the verdict's "
        f"{doc['verdict_floor']:.3g}{_floor_source(doc)}.",
        "",
        "| channel | chi2/N before | chi2/N after | RMSE before | RMSE after |",
        "|---|---|---|---|---|",
    ]
    for c in channels:
        lines.append(
            f"| {c} | {doc['gap_before'][c]:.3g} | {doc['gap_after'][c]:.3g} | "
            f"{doc['rmse_before'][c]:.3g} | {doc['rmse_after'][c]:.3g} |"
        )
    lines += _localisation_lines(doc)
    if "rmae_check" in doc:
        rc = doc["rmae_check"]
        lines += ["", "RMAE initial training, then plain estimation of theta from (f, l) on the "
                  f"measured rest frames: RMSE {rc['theta_rmse_nominal_rad']:.4f} rad from the "
                  f"nominal twin, {rc['theta_rmse_corrected_rad']:.4f} rad from the corrected "
                  f"twin ({rc['samples']} training frames each)."]  # fmt: skip
        if "theta_rmse_geometric_nominal_rad" in rc:
            lines += ["", "The same from the geometric model the learner trains on "
                      f"({rc['geometric_samples']} samples each): RMSE "
                      f"{rc['theta_rmse_geometric_nominal_rad']:.4f} rad from the nominal "
                      f"description, {rc['theta_rmse_geometric_corrected_rad']:.4f} rad from "
                      "the corrected one."]  # fmt: skip
    lines += ["", "## Candidates tried", "", "| round | candidate | screen chi2 | held-out chi2/N "
              "| BIC | result |", "|---|---|---|---|---|---|"]  # fmt: skip
    for t in sel.trials:
        res = (
            "accepted"
            if t.round < len(sel.accepted) and sel.accepted[t.round] == t.candidate.key
            else ("; ".join(t.reasons) or "passed, not best")
        )
        lines.append(f"| {t.round} | {t.candidate.key} | {t.screen_chi2:.4g} | "
                     f"{t.fit.held_chi2n:.4g} | {t.fit.bic:.5g} | {res} |")  # fmt: skip
    lines += _screen_lines(doc.get("screening", []))
    if doc.get("look_alikes"):
        lines += ["", "## Look-alikes: said, not guessed", ""]
        for la in doc["look_alikes"]:
            kind = la.get("kind", "exact" if la.get("exact") else "tie")
            if kind == "exact":
                how = "the same data exactly"
            elif kind == "excluded":
                how = "a known look-alike, left out by --exclude: the data was not asked"
            else:
                how = "held-out chi2/N {:.4g} and {:.4g}".format(*la["held_out_chi2n"])
                if kind == "at_floor":
                    how += ", both at the noise floor"
                elif kind == "two_for_one":
                    how += ": the two together fit as well as the one, which is taken"
            rec = (
                f"Record that with `rmae gap record --program {la['program']}`."
                if la.get("program")
                else "No recording of this kind separates them."
            )
            lines.append(f"- {la['taken']} or {la['alike']} ({how}): {la['separate_by']}. {rec}")
    for name, why in doc.get("not_tried", {}).items():
        lines += ["", f"Not tried: {name} ({why}; a slow drift it would cause stays in the gap)."]
    lines += ["", f"Run time: {timing_s:.1f} s", ""]
    lines += [f"![{p}]({p})" for p in plots]
    return "\n".join(lines) + "\n"


def _localisation_lines(doc: dict[str, Any]) -> list[str]:
    """Where the gap lives before the correction and what is left after it."""
    lines = ["", "## Where the gap lives", ""]
    loc = doc.get("localisation", {})
    for w in loc.get("worst_channels", []):
        post = ", ".join(f"{k} {v:.3g}" for k, v in w["by_posture"].items())
        vel = ", ".join(f"{k} {v:.3g}" for k, v in w["by_velocity_sign"].items())
        lines.append(f"- before, {w['channel']}: chi2/N {w['chi2n']:.3g}; by posture {post}; "
                     f"by velocity sign {vel}; mean residual {w['mean_residual']:.3g}")  # fmt: skip
    left = doc.get("remaining")
    if left is not None:
        post = ", ".join(f"{b['from_deg']:.0f}..{b['to_deg']:.0f} deg {b['chi2n']:.3g}"
                         for b in left["by_posture"])  # fmt: skip
        bands = ", ".join(f"{k} {v:.0%}" for k, v in left["by_band"].items())
        lines += [f"- after (held out), {left['channel']}: by {left['posture_joint']} posture "
                  f"{post}; excess power by band {bands}; worst muscle #{left['worst_muscle']}, "
                  f"worst joint {left['worst_joint_name']}"]  # fmt: skip
        rej = left.get("best_rejected")
        if rej is not None:
            vals = ", ".join(f"{k} = {v:.4g}" for k, v in rej["params"].items())
            lines.append(f"- best rejected try: {rej['candidate']} ({vals}), held-out chi2/N "
                         f"{rej['held_out_chi2n']:.3g}: {'; '.join(rej['why'])}")  # fmt: skip
    return lines


def _screen_lines(rows: list[dict[str, Any]], top: int = 8) -> list[str]:
    """The best ``top`` of each round's screen (all of it is in report.json["screening"])."""
    lines = ["", "## Screen (one-step linearised fit of every candidate)", "",
             "| round | rank | candidate | screened drop | of the best | estimate | fitted |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        if r["rank"] > top:
            continue
        est = ", ".join(f"{k} = {v:.3g}" for k, v in r["estimate"].items())
        lines.append(f"| {r['round']} | {r['rank']} | {r['candidate']} | {r['screened_drop']:.1%} "
                     f"| {r['of_best']:.0%} | {est} | {r['why']} |")  # fmt: skip
    n = len(rows)
    lines += ["", f"{n} screened in all, {sum(r['replays'] for r in rows)} replays; "
              f"{sum(r['fitted'] for r in rows)} fully fitted."]  # fmt: skip
    return lines
