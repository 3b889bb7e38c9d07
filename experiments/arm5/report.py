"""Aggregate per-seed results of the arm5 experiment into results.json, report.md and plots.

results.json has elbow1's shape (``estimator.<cell>.<method>`` and ``controller.<cell>.<method>``,
each ``{mean, std, per_seed}``), the paper's numbers, the orderings per seed, the detection
cases, the peak tensions, the hidden effects and the corrected-twin row.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from experiments.elbow1 import CELLS
from experiments.reporting import save_figure, seed_stats, subplots, write_json

PAPER = {
    "estimator": {
        "no_rupture_before_ol": {"plain": 0.78},
        "no_rupture_after_ol": {"plain": 0.33},
        "rupture_before_ol": {"A_prime": 0.50},
        "rupture_after_ol_without_r": {"A_prime": 0.44},
        "rupture_after_ol_with_r": {"A_prime": 0.27},
    },
    "controller": {
        "no_rupture_before_ol": {"without_r": 0.64},
        "no_rupture_after_ol": {"without_r": 0.36},
        "rupture_before_ol": {"with_r": 0.37},
        "rupture_after_ol_without_r": {"with_r": 0.35},
        "rupture_after_ol_with_r": {"with_r": 0.25},
    },
}
PAPER_PEAKS_N = {"8": 69.0, "9": 38.0, "8_after_cut": 100.0}
METHODS = {"estimator": ("plain", "A", "A_prime"), "controller": ("without_r", "with_r")}


def tables(seeds: list[dict[str, Any]]) -> dict[str, Any]:
    """``{estimator, controller}.<cell>.<method>`` as {mean, std, per_seed} over ``seeds``."""
    out: dict[str, Any] = {}
    for table, methods in METHODS.items():
        out[table] = {
            cell: {
                m: seed_stats([s[table][cell][m] for s in seeds])
                for m in methods
                if m in seeds[0][table].get(cell, {})
            }
            for cell in CELLS
        }
    return out


def orderings(seeds: list[dict[str, Any]]) -> dict[str, list[bool]]:
    """The issue's three claims (the second split in two), per seed; the rupture claims only
    where the seeds have the rupture cells."""
    checks: dict[str, list[bool]] = {}
    for s in seeds:
        e, c = s["estimator"], s["controller"]
        before, after = "no_rupture_before_ol", "no_rupture_after_ol"
        oks = {
            "ol_lowers_rmse_est": e[after]["plain"] < e[before]["plain"],
            "ol_lowers_rmse_control": c[after]["without_r"] < c[before]["without_r"],
        }
        if "rupture_after_ol_with_r" in e:
            rb = e["rupture_before_ol"]["A_prime"]
            wo = e["rupture_after_ol_without_r"]["A_prime"]
            w = e["rupture_after_ol_with_r"]["A_prime"]
            cw = c["rupture_after_ol_with_r"]["with_r"]
            oks["Aprime_with_r_beats_Aprime_without_r"] = w < wo
            oks["Aprime_with_r_beats_Aprime_before_ol"] = w < rb
            oks["controller_after_ol_with_r_beats_after_ol_without_r"] = (
                cw < c["rupture_after_ol_without_r"]["with_r"]
            )
        for name, ok in oks.items():
            checks.setdefault(name, []).append(bool(ok))
    return checks


def aggregate(seeds: list[dict[str, Any]], corrected: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = tables(seeds)
    out["paper"] = {**PAPER, "peak_tension_n": PAPER_PEAKS_N}
    out["orderings"] = orderings(seeds)
    out["detection"] = {
        name: [s["detection"][name] for s in seeds]
        for name in seeds[0]["detection"]
        if isinstance(seeds[0]["detection"][name], dict)
    }
    out["detection"]["alarms_during_learning"] = [
        s["detection"].get("alarms_during_learning") for s in seeds
    ]
    out["peak_tension_n"] = [s["peak_tension_n"] for s in seeds]
    out["hidden_effects"] = seeds[0]["hidden_effects"]
    out["rupture_kind"] = seeds[0]["rupture_kind"]
    out["anchor"] = seeds[0]["anchor"]
    out["initial_training"] = [s["initial_training"] for s in seeds]
    if corrected:
        ct = tables(corrected)
        out["corrected_twin"] = {
            table: {cell: row for cell, row in ct[table].items() if row} for table in ct
        }
        out["corrected_twin"]["orderings"] = orderings(corrected)
    return out


def write_report(
    out_dir: Path,
    seeds: list[dict[str, Any]],
    corrected: list[dict[str, Any]],
    extra: dict[str, Any],
) -> dict[str, Any]:
    """results.json, seeds.json, report.md and the plots; ``extra`` (elapsed_s, quick, the gap
    summary) goes into results.json as it is."""
    out_dir.mkdir(parents=True, exist_ok=True)
    res = {**aggregate(seeds, corrected), **extra}
    write_json(out_dir / "results.json", res, indent=1)
    write_json(out_dir / "seeds.json", {"geometric": seeds, "corrected_twin": corrected}, indent=1)
    _plots(out_dir, seeds, corrected)
    from experiments.arm5.markdown import markdown

    (out_dir / "report.md").write_text(markdown(res, len(seeds)))
    return res


def _plots(out_dir: Path, seeds: list[dict[str, Any]], corrected: list[dict[str, Any]]) -> None:
    fig, ax = subplots(figsize=(8, 4))
    win = 100  # 10 s of the 0.1 s curve
    for rows, style in ((seeds, "-"), (corrected, "--")):
        for s in rows:
            cur = s["curves"]["ol_intact"]
            t, e = np.asarray(cur["t_s"]), np.asarray(cur["rmse_est"])
            if len(e) < win:
                continue
            smooth = np.convolve(e, np.ones(win) / win, mode="valid")
            label = f"seed {s['seed']}, {s['init']} init (10 s mean)"
            ax.plot(t[win - 1 :], smooth, style, lw=1.3, label=label)
    ax.set_xlabel("plant time [s]")
    ax.set_ylabel("RMSE_est, plain [rad]")
    ax.set_title("arm5: RMSE_est during online learning (intact)")
    ax.legend(fontsize=6)
    save_figure(fig, out_dir / "learning_curve.png")

    fig, axes = subplots(1, 2, figsize=(12, 4))
    for ax, table in zip(axes, METHODS, strict=True):
        labels, means, stds = [], [], []
        for cell in CELLS:
            for m in METHODS[table]:
                vals = [s[table][cell][m] for s in seeds if m in s[table].get(cell, {})]
                if vals:
                    labels.append(f"{cell}\n{m}")
                    means.append(float(np.mean(vals)))
                    stds.append(float(np.std(vals)))
        x = np.arange(len(labels))
        ax.bar(x, means, yerr=stds, capsize=3)
        ax.set_xticks(x, labels, rotation=70, fontsize=6)
        ax.set_ylabel("rad")
        ax.set_title(f"{table} (mean ± std over {len(seeds)} seeds)", fontsize=9)
    save_figure(fig, out_dir / "errors.png")
