"""Aggregate per-seed results of the 1-DOF experiment into results.json, report.md and plots."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from experiments.elbow1 import CELLS
from experiments.reporting import md_table, save_figure, seed_stats, subplots, write_json
from rmae.params import OnlineParams
from schemas.robots import load_robot

PAPER_EST = {
    "no_rupture_before_ol": {"plain": 0.056},
    "no_rupture_after_ol": {"plain": 0.026},
    "rupture_before_ol": {"plain": 0.40, "A": 0.13, "A_prime": 0.037},
    "rupture_after_ol_without_r": {"plain": 0.17, "A": 0.15, "A_prime": 0.11},
    "rupture_after_ol_with_r": {"plain": 0.73, "A": 0.097, "A_prime": 0.021},
}
PAPER_CTL = {
    "no_rupture_before_ol": {"without_r": 0.070},
    "no_rupture_after_ol": {"without_r": 0.014},
    "rupture_before_ol": {"without_r": 0.058, "with_r": 0.025},
    "rupture_after_ol_without_r": {"without_r": 0.081, "with_r": 0.025},
    "rupture_after_ol_with_r": {"without_r": 0.020, "with_r": 0.0089},
}
EST_METHODS = ("plain", "A", "A_prime")
ELBOW1_F_BIAS_N = load_robot("elbow1").control.f_bias_n  # results without the field ran with it
DEFAULT_ONLINE_LR = OnlineParams().lr  # likewise for the online step size
NOTES = """## How it was run

- Twin: sim_plant's MuJoCo elbow1 (3 muscles, #3 wraps the elbow cylinder; the geometric model
  uses straight lines and is up to 74 mm off for #3 at full flexion). Sensor noise σ: θ 1 mrad,
  f 0.3 N, l 0.05 mm. Lock-step, one frame per 10 ms period.
{bias}
- Initial training: rmae defaults (40 000 geometric samples with f in [0, 200] N, minibatches of
  100, 100 epochs, lr 3e-3 → 3e-5, best test epoch kept).
{anchor}
{lr}
{rupture}
{store}
- RMSE_est: mean over every frame of the evaluation run (5 targets × 2.5 s = 12.5 s) of
  |θ_est − θ_true|; the three estimators read the same frames (of the controller-without-r run).
  RMSE_control: |θ_ref − θ_true| at the end of each 0.5 s rest, mean over the 5 targets.
- z-search: the paper's 10 γ candidates plus 3 Gauss-Newton candidates per epoch (rmae.zsearch).
{floor}
{a_prime}
- Detection: the detector takes the learner's samples during the intact learning run (it is
  silent there), then #2 is cut (a) or its wire end comes off by 57 mm (b) half way through a
  motion; the flagged muscle gets the pull test, and (b) the L_verify re-initialisation.
"""
CTL_METHODS = ("without_r", "with_r")
PLOT_DPI = 120  # finer than the other writers' (reporting.DPI): the results' PNGs were taken at it
FLOOR_NOTES = {
    "zero": "- The controller's tension term is the paper's w1‖f‖ (`--tension-floor zero`).",
    "bias": "- The controller's tension term is w1‖f − f_bias‖ (`--tension-floor bias`; the "
    "paper's is w1‖f‖),\n  0 for the ruptured muscle.",
}
A_PRIME_NOTES = {
    "substituted": "- A' starts its z-search from method A's substitution (the cut muscle's f set "
    "to 0, its l\n  predicted from the previous estimate), as the estimator service does; "
    "`--a-prime-start reading`\n  is the paper's start from the raw readings.",
    "reading": "- A' starts its z-search from the raw readings (the paper's start).",
}
ANCHOR_NOTES = {
    "none": "- Online learning: the paper's parameters; the (0, 0, 0) row is left out because "
    "elbow1's length\n  encoders read 0 near θ = 1.2 rad, so (0, 0, 0) is not a state of this "
    "robot.",
    "zero": "- Online learning: the paper's parameters, with its (0, 0, 0) row in every update "
    "(not a state\n  of elbow1, whose length encoders read 0 near θ = 1.2 rad).",
    "calibration": "- Online learning: the paper's parameters; the extra row of every update is "
    "elbow1's\n  calibration state in place of (0, 0, 0): θ = {theta}, f = 0, l = {l}\n  "
    "(the nominal posture, where the encoders were zeroed, with slack wires).",
}


_stats = seed_stats


def aggregate(seeds: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"estimator": {}, "controller": {}, "detection": {}}
    for table, methods in (("estimator", EST_METHODS), ("controller", CTL_METHODS)):
        for cell in CELLS:
            row = {
                m: _stats([s[table][cell][m] for s in seeds])
                for m in methods
                if m in seeds[0][table].get(cell, {})
            }
            out[table][cell] = row
    det = [s["detection"] for s in seeds]
    out["detection"] = {
        "alarms_during_learning": [d.get("alarms_during_learning") for d in det],
        "a": [d["a"] for d in det],
        "b": [d["b"] for d in det],
    }
    out["orderings"] = orderings(seeds)
    out["ordering_details"] = ordering_details(seeds)
    for name in ("a_gain", "l_share"):
        per = [s.get(name, {}) for s in seeds]
        out[name] = {
            cell: _stats([g[cell] for g in per]) for cell in CELLS if all(cell in g for g in per)
        }
    out["initial_training"] = [s["initial_training"] for s in seeds]
    out["anchor"] = seeds[0].get("anchor", {"kind": "none", "theta_rad": [], "l_mm": []})
    out["a_prime_start"] = seeds[0].get("a_prime_start", "reading")
    out["tension_floor"] = seeds[0].get("tension_floor", "zero")
    out["tension_bound"] = seeds[0].get("tension_bound", "none")
    out["rupture_hold_mm"] = seeds[0].get("rupture_hold_mm")
    out["rupture_wind"] = seeds[0].get("rupture_wind", False)
    out["f_bias_n"] = seeds[0].get("f_bias_n", ELBOW1_F_BIAS_N)
    out["online_lr"] = seeds[0].get("online_lr", DEFAULT_ONLINE_LR)
    out["carried_samples"] = [
        s["curves"].get("ol_rupture_without_r", {}).get("carried_samples", 0) for s in seeds
    ]
    return out


def orderings(seeds: list[dict[str, Any]]) -> dict[str, list[bool]]:
    """The paper's ordering claims, per seed."""
    checks: dict[str, list[bool]] = {}

    def add(name: str, ok: bool) -> None:
        checks.setdefault(name, []).append(bool(ok))

    for s in seeds:
        e, c = s["estimator"], s["controller"]
        add(
            "ol_lowers_rmse_est",
            e["no_rupture_after_ol"]["plain"] < e["no_rupture_before_ol"]["plain"],
        )
        add(
            "ol_lowers_rmse_control",
            c["no_rupture_after_ol"]["without_r"] < c["no_rupture_before_ol"]["without_r"],
        )
        rb = e["rupture_before_ol"]
        add("rupture_before_ol_Aprime_lt_A_lt_plain", rb["A_prime"] < rb["A"] < rb["plain"])
        rw, ro = e["rupture_after_ol_with_r"], e["rupture_after_ol_without_r"]
        best = min(min(e[cell][m] for m in e[cell]) for cell in CELLS[2:])
        add("Aprime_after_ol_with_r_is_best", rw["A_prime"] <= best)
        add(
            "A_and_Aprime_with_r_beat_without_r",
            rw["A"] < ro["A"] and rw["A_prime"] < ro["A_prime"],
        )
        add(
            "controller_with_r_beats_without_r",
            all(c[cell]["with_r"] < c[cell]["without_r"] for cell in CELLS[2:]),
        )
        add(
            "controller_best_after_ol_with_r",
            c["rupture_after_ol_with_r"]["with_r"] <= min(c[cell]["with_r"] for cell in CELLS[2:]),
        )
    return checks


def ordering_details(seeds: list[dict[str, Any]]) -> dict[str, dict[str, int]]:
    """Where two of the claims fail: the controller with r against without r column by column,
    and how many seeds each other estimate beat A' after online learning with r."""
    per_column = {
        cell: sum(
            s["controller"][cell]["with_r"] < s["controller"][cell]["without_r"] for s in seeds
        )
        for cell in CELLS[2:]
    }
    beaten: dict[str, int] = {}
    for s in seeds:
        e = s["estimator"]
        best = e["rupture_after_ol_with_r"]["A_prime"]
        for cell in CELLS[2:]:
            for m, v in e[cell].items():
                if (cell, m) != ("rupture_after_ol_with_r", "A_prime") and v < best:
                    beaten[f"{cell}/{m}"] = beaten.get(f"{cell}/{m}", 0) + 1
    return {
        "controller_with_r_beats_without_r": per_column,
        "Aprime_after_ol_with_r_beaten_by": beaten,
    }


def _per_cell(stats: dict[str, Any]) -> list[str]:
    """One line per cell: mean ± std over seeds, then each seed's value."""
    lines = []
    for cell, st in stats.items():
        seeds_txt = ", ".join(f"{v:.2f}" for v in st["per_seed"])
        lines.append(f"- {cell}: {st['mean']:.2f} ± {st['std']:.2f} ({seeds_txt})")
    return lines


def write_report(
    out_dir: Path, seeds: list[dict[str, Any]], elapsed_s: float, quick: bool
) -> dict[str, Any]:
    out_dir.mkdir(parents=True, exist_ok=True)
    res = aggregate(seeds)
    res["elapsed_s"] = elapsed_s
    res["quick"] = quick
    write_json(out_dir / "results.json", res, indent=1)
    write_json(out_dir / "seeds.json", seeds, indent=1)
    _plots(out_dir, seeds)
    (out_dir / "report.md").write_text(_markdown(res, len(seeds), elapsed_s, quick))
    return res


def _cell(res: dict[str, Any], paper: dict[str, Any], table: str, cell: str, m: str) -> str:
    if m not in res[table].get(cell, {}):
        return "–"
    s = res[table][cell][m]
    return f"{s['mean']:.4f} ± {s['std']:.4f} (paper {paper[cell][m]})"


def _table(
    res: dict[str, Any], paper: dict[str, Any], table: str, methods: tuple[str, ...]
) -> list[str]:
    """One row per method, one column per cell."""
    rows = [[m, *(_cell(res, paper, table, c, m) for c in CELLS)] for m in methods]
    return md_table(["", *CELLS], rows)


def _markdown(res: dict[str, Any], n: int, elapsed_s: float, quick: bool) -> str:
    lines = [
        f"# elbow1: the paper's 1-DOF experiments ({n} seeds{', quick' if quick else ''})",
        "",
        f"Wall time {elapsed_s:.0f} s. Values: mean ± std over seeds [rad], "
        "the paper's number in brackets.",
        "",
        "## State estimator, RMSE_est",
        "",
        *_table(res, PAPER_EST, "estimator", EST_METHODS),
        "",
        "## Controller, RMSE_control",
        "",
        *_table(res, PAPER_CTL, "controller", CTL_METHODS),
    ]
    lines += ["", "## Orderings (per seed)", ""]
    for name, oks in res["orderings"].items():
        lines.append(f"- {name}: {sum(oks)}/{len(oks)}")
    details = res.get("ordering_details")
    if details:
        cols = details["controller_with_r_beats_without_r"]
        beaten = details["Aprime_after_ol_with_r_beaten_by"]
        lines += [
            "",
            "The controller with r beats the one without r, per column (seeds): "
            + ", ".join(f"{c} {k}" for c, k in cols.items())
            + ". A' after online learning with r was beaten by (seeds): "
            + (", ".join(f"{c} {k}" for c, k in sorted(beaten.items())) or "none")
            + ".",
        ]
    if res.get("a_gain"):
        lines += [
            "",
            "Method A's ∂θ_est/∂θ_prev (median over the evaluation frames; mean ± std over seeds): "
            "near 0 it reads the intact muscles, near 1 it repeats its previous estimate.",
            "",
        ]
        lines += _per_cell(res["a_gain"])
    if res.get("l_share"):
        lines += [
            "",
            "The cut muscle's share of the plain estimate, ∂θ_est/∂l_2 · ∂l_2/∂θ (median over the "
            "evaluation frames; mean ± std over seeds): near 0 the network ignores #2's length "
            "reading, so its frozen value costs nothing; method A's ∂θ_est/∂θ_prev is about the "
            "same number.",
            "",
        ]
        lines += _per_cell(res["l_share"])
    det = res["detection"]
    lines += [
        "",
        "## Detection and verification",
        "",
        f"- alarms during the intact learning run (frames): {det['alarms_during_learning']}",
    ]
    for kind in ("a", "b"):
        for k, d in enumerate(det[kind]):
            lines.append(
                f"- seed {k}, rupture ({kind}): detected {d.get('detected')}, "
                f"after {d.get('time_to_detect_s', float('nan')):.2f} s, flagged "
                f"{d.get('flagged_muscles')} (over C: {d.get('over_threshold')}), "
                f"verdicts {d.get('verdicts')}"
                + (
                    f", re-initialised length error {d['reinit_error_mm']:.1f} mm "
                    f"(reading was {d['reading_error_before_mm']:.1f} mm off)"
                    if "reinit_error_mm" in d
                    else ""
                )
            )
    lines += [
        "",
        "Plots: learning_curve.png, control_errors.png.",
        "",
        _notes(res),
    ]
    return "\n".join(lines) + "\n"


def _notes(res: dict[str, Any]) -> str:
    anchor, carried = res["anchor"], res["carried_samples"]

    def mm(values: list[float], unit: str) -> str:
        return "(" + ", ".join(f"{v:.2f}" for v in values) + f") {unit}"

    line = ANCHOR_NOTES[anchor["kind"]].format(
        theta=mm(anchor["theta_rad"], "rad"), l=mm(anchor["l_mm"], "mm")
    )
    if any(carried):
        store = (
            "- Learning with #2 ruptured: with r from an empty store (verdict (a) deletes the\n"
            "  samples); without r nothing was verified, so nothing was deleted: that run starts\n"
            f"  with the intact run's {min(carried)}–{max(carried)} samples."
        )
    else:
        store = "- Learning with #2 ruptured: with and without r, each from an empty store."
    start = A_PRIME_NOTES[res["a_prime_start"]]
    hold = res.get("rupture_hold_mm")
    rupture = "- Rupture: #2 transmits no force and its length reading " + (
        "follows its command: the slack wire's motor winds\n  under f_bias to the over-wind "
        "stop, l_ref − 100 mm (`--rupture-wind`)."
        if res.get("rupture_wind", False)
        else "stays at its value at the rupture."
        if hold is None
        else f"stays at {hold:g} mm."
    )
    floor = FLOOR_NOTES[res.get("tension_floor", "zero")]
    if res.get("tension_bound", "none") == "bias":
        floor += (
            "\n- No planned tension under f_bias, the least stiffness control holds "
            "(`--tension-bound bias`:\n  + w_bound‖min(0, f − f_bias)‖ over the intact "
            "muscles, w_bound = 10; not in the paper)."
        )
    fb = res.get("f_bias_n", ELBOW1_F_BIAS_N)
    bias = f"- Stiffness control: f_bias = {fb:g} N" + (
        " (elbow1's)."
        if fb == ELBOW1_F_BIAS_N
        else f" (`--f-bias-n`; elbow1's is {ELBOW1_F_BIAS_N:g} N), the encoders\n"
        "  zeroed at the nominal posture under it."
    )
    lr = res.get("online_lr", DEFAULT_ONLINE_LR)
    lr_line = f"- Online updates: Adam, lr {lr:g}" + (
        " (Adam's default; the paper gives none)."
        if lr == DEFAULT_ONLINE_LR
        else f" (`--online-lr`; the default is {DEFAULT_ONLINE_LR:g})."
    )
    return NOTES.format(
        anchor=line,
        lr=lr_line,
        store=store,
        a_prime=start,
        rupture=rupture,
        floor=floor,
        bias=bias,
    )


def _plots(out_dir: Path, seeds: list[dict[str, Any]]) -> None:
    fig, ax = subplots(figsize=(8, 4))
    for s in seeds:
        cur = s["curves"]["ol_intact"]
        t, e = np.asarray(cur["t_s"]), np.asarray(cur["rmse_est"])
        win = max(1, int(20.0 / 0.1))
        smooth = np.convolve(e, np.ones(win) / win, mode="valid")
        ax.plot(t, e, lw=0.3, alpha=0.4)
        ax.plot(t[win - 1 :], smooth, lw=1.5, label=f"seed {s['seed']} (20 s mean)")
    ax.set_xlabel("plant time [s]")
    ax.set_ylabel("RMSE_est [rad]")
    ax.set_title("RMSE_est during online learning (intact)")
    ax.legend(fontsize=7)
    save_figure(fig, out_dir / "learning_curve.png", dpi=PLOT_DPI)

    # each seed has its own targets: the error against the target's angle shows where in the
    # range the controller misses
    th = np.concatenate([_target_angles(s) for s in seeds])
    fig, axes = subplots(1, len(CELLS), figsize=(16, 3.8), sharey=True)
    for ax, cell in zip(axes, CELLS, strict=True):
        for m, mark in (("without_r", "o"), ("with_r", "s")):
            key = m + "_per_target"
            if key not in seeds[0]["controller"][cell]:
                continue
            errs = np.concatenate([s["controller"][cell][key] for s in seeds])
            mean = float(errs.mean())
            ax.scatter(th, errs, marker=mark, s=18, alpha=0.7, label=f"{m} (mean {mean:.3f})")
        ax.set_title(cell, fontsize=8)
        ax.set_xlabel("target θ_ref [rad]" if seeds[0].get("targets_rad") else "target")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("|θ_ref − θ| at rest [rad]")
    fig.suptitle(f"Control error per evaluation target ({len(seeds)} seeds)", fontsize=9)
    save_figure(fig, out_dir / "control_errors.png", dpi=PLOT_DPI)


def _target_angles(seed: dict[str, Any]) -> np.ndarray:
    """A seed's evaluation targets (first joint) [rad]; their index for results without them."""
    targets = seed.get("targets_rad")
    n = len(seed["controller"][CELLS[0]]["without_r_per_target"])
    return np.asarray(targets, dtype=float)[:, 0] if targets else np.arange(n) + 1.0
