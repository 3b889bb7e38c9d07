"""What a scenario run leaves behind besides its numbers: the text the demo prints, DIR/report.md
and its plots (joints.png, anomaly.png, anomaly_rupture.png), DIR/summary.json (``summary``) and
DIR/series.json, the plotted traces (thinned to 20 Hz, except every anomaly report in the 5 s after
the rupture, drawn in anomaly_rupture.png).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from experiments.harness.plan import EVAL_PHASES
from experiments.harness.recorder import Series
from experiments.reporting import md_table, save_figure, subplots, write_json

KEYS = EVAL_PHASES


def timeline_text(summary: dict[str, Any]) -> str:
    lines = ["  t [s]  service      event"]
    for e in summary["timeline"]:
        detail = ", ".join(f"{k}={v}" for k, v in e["detail"].items() if k not in ("d", "r"))
        lines.append(f"{e['t_s']:7.2f}  {e['service']:<12} {e['event']:<18} {detail}"[:160])
    return "\n".join(lines)


def metrics_text(summary: dict[str, Any]) -> str:
    rows = ["                  " + "".join(f"{k:>18}" for k in KEYS)]
    for name in ("rmse_control_rad", "rmse_est_rad"):
        vals = summary[name]
        rows.append(
            f"{name:<18}"
            + "".join(f"{'-' if vals[k] is None else f'{vals[k]:.4f}':>18}" for k in KEYS)
        )
    r = summary["rupture"]
    rows.append(
        f"rupture #{r['muscle']} injected ({r['injected']}): verdict {r['verdict']}, "
        f"detected at {r['detected_at_s']} s, verified at {r['verified_at_s']} s; "
        f"false alarms before it: {summary['false_alarms_before_rupture']}"
    )
    rows.append(
        "rupture-state version seen: "
        + ", ".join(f"{k}={v}" for k, v in summary["rupture_state_version_seen"].items())
    )
    n = summary.get("learner")
    if n is not None:
        rows.append(
            f"learner: {n['samples']} samples learned after a clean anomaly report, "
            f"{n['samples_unchecked']} unchecked, {n['samples_dropped']} dropped (frame "
            f"flagged), {n['samples_gated']} over the gate; {n['updates']} updates"
        )
    rows += _margin_text(summary)
    c = summary.get("controller")
    if c is not None:
        bound = {"bias": "plans kept at f_bias or more", "none": "the paper's L_control"}
        uses_r = {True: "with r", False: "without r"}.get(c["use_rupture"], "r use not reported")
        rows.append(
            f"controller: {uses_r}, tension bound {c['tension_bound']} "
            f"({bound.get(c['tension_bound'], 'not reported')}; RMAE_CONTROLLER_TENSION_BOUND)"
        )
    return "\n".join(rows)


def _margin_text(summary: dict[str, Any]) -> list[str]:
    """How far the cut muscle's d went past the threshold, and how quiet the others were."""
    m, r = summary.get("detection"), summary["rupture"]
    if not m or not m.get("muscles") or m.get("threshold") is None:
        return []
    before, after = m.get("d_peak_before_rupture"), m.get("d_peak_after_rupture")
    c, muscles, late = m["threshold"], m["muscles"], m.get("detected_after_s")
    parts = []
    by = m.get("first_alarm_raised_by") or {}
    raised = by.get(str(r.get("muscle")))
    if raised == "guard" and before is not None and max(before) == 0.0 and late is not None:
        return [
            f"detection: #{r['muscle']} raised by the model-free guard {late:.2f} s after the "
            "rupture (its tension collapsed); the learned detector had no anomaly model yet"
        ]
    if after is not None and r.get("muscle") in muscles:
        d = after[muscles.index(r["muscle"])]
        when = "no alarm" if late is None else f"alarm {late:.2f} s after the rupture"
        who = f", raised by the {raised}" if raised in ("model", "guard") else ""
        who = ", raised by the model and the guard" if raised == "both" else who
        parts.append(
            f"#{r['muscle']}'s d reached {d:.1f} by the first alarm, C = {c:g} ({when}{who})"
        )
    if before is not None:
        parts.append(f"before the rupture every d stayed at or under {max(before):.1f}")
    return ["detection: " + "; ".join(parts)] if parts else []


def _per_target_md(summary: dict[str, Any]) -> list[str]:
    """One row per evaluation phase: each target's control error (the means hide the tails)."""
    per = summary.get("control_errors_rad") or {}
    n = max((len(v) for v in per.values()), default=0)
    if n == 0:
        return []
    targets = summary.get("eval_targets_rad") or []

    def head(k: int) -> str:
        if k >= len(targets):
            return str(k + 1)
        return f"{k + 1}: θ_ref " + ", ".join(f"{x:.2f}" for x in targets[k])

    header = ["phase", *(head(k) for k in range(n))]
    rows = [[phase, *(f"{e:.3f}" for e in errs)] for phase, errs in per.items()]
    return ["Control error per evaluation target [rad]:", "", *md_table(header, rows), ""]


def write_outputs(
    out: Path, summary: dict[str, Any], series: Series, extra: dict[str, Any]
) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "summary.json", summary, indent=2)
    # the plotted traces, for replotting or a closer look (20 Hz; every report after the rupture)
    write_json(out / "series.json", dataclasses.asdict(series))
    plots = _plots(out, summary, series)
    md = [
        "# RMAE bus run",
        "",
        f"Robot `{summary['robot']}`.",
        "",
        "## Errors",
        "",
        "```",
        metrics_text(summary),
        "```",
        "",
        *_per_target_md(summary),
        "## Timeline",
        "",
        "```",
        timeline_text(summary),
        "```",
        "",
        "## Run",
        "",
        "```",
        json.dumps(extra, indent=2),
        "```",
        "",
    ]
    md += [f"![{p.stem}]({p.name})" for p in plots]
    (out / "report.md").write_text("\n".join(md) + "\n")


def _plots(out: Path, summary: dict[str, Any], s: Series) -> list[Path]:
    paths = []
    marks = [
        (e["t_s"], e["event"])
        for e in summary["timeline"]
        if e["event"] in ("rupture_injected", "anomaly", "rupture_state")
        or e["event"].startswith("phase_")
    ]
    if s.t_s:
        fig, ax = subplots(figsize=(11, 4))
        th, ref = np.asarray(s.theta), np.asarray(s.theta_ref)
        for j in range(th.shape[1]):
            ax.plot(s.t_s, th[:, j], lw=0.8, label=f"θ{j} measured")
            ax.plot(s.t_s, ref[:, j], lw=0.8, ls="--", label=f"θ{j} target")
        if s.est_t_s:
            est = np.asarray(s.est)
            ax.plot(s.est_t_s, est[:, 0], lw=0.6, alpha=0.7, label="θ0 estimated")
        _marks(ax, marks)
        ax.set_xlabel("plant time [s]")
        ax.set_ylabel("joint angle [rad]")
        ax.legend(fontsize=7, ncol=3)
        paths.append(save_figure(fig, out / "joints.png"))
    det = summary.get("detection") or {}
    numbers = det.get("muscles")
    c = det.get("threshold") or 30.0
    for name, t_s, d_rows, zoom in (
        ("anomaly.png", s.d_t_s, s.d, False),
        ("anomaly_rupture.png", s.cut_t_s, s.cut_d, True),
    ):
        if not t_s:
            continue
        fig, ax = subplots(figsize=(11, 3))
        d = np.asarray(d_rows)
        for j in range(d.shape[1]):
            label = f"d #{numbers[j] if numbers else j + 1}"
            ax.plot(t_s, d[:, j], lw=0.8, marker="." if zoom else None, ms=2, label=label)
        ax.axhline(c, color="k", lw=0.6, ls=":")
        ax.set_yscale("symlog", linthresh=10.0)
        ax.set_ylim(bottom=0.0)
        ticks = [
            x for x in (0, 5, 10, c, 100, 300, 1000, 3000) if x <= max(float(d.max()), c) * 1.5
        ]
        ax.set_yticks(ticks, [f"{x:g}" for x in ticks])
        if zoom:
            ax.set_xlim(t_s[0], t_s[-1])
        _marks(ax, [m for m in marks if not zoom or t_s[0] <= m[0] <= t_s[-1]])
        ax.set_xlabel("plant time [s]")
        ax.set_ylabel("anomaly score d_j")
        if zoom:
            ax.set_title(
                "every anomaly report after the rupture, and the tensions the guard watches",
                fontsize=8,
            )
        ax.legend(fontsize=7, ncol=5, loc="upper left")
        if zoom and s.cut_f_t_s:
            ax2 = ax.twinx()
            f = np.asarray(s.cut_f)
            for j in range(f.shape[1]):
                label = f"f #{numbers[j] if numbers else j + 1}"
                ax2.plot(s.cut_f_t_s, f[:, j], lw=0.7, ls="--", label=label)
            ax2.set_ylabel("tension [N]")
            ax2.legend(fontsize=7, ncol=5, loc="upper right")
        paths.append(save_figure(fig, out / name))
    return paths


def _marks(ax: Any, marks: list[tuple[float, str]]) -> None:
    """A line per event with its name beside it; names that would overlap (the rupture, its alarm
    and verdict come within a second or two) are moved right just enough to stand side by side."""
    lo, hi = ax.get_xlim()
    width_pt = ax.get_position().width * ax.figure.get_figwidth() * 72.0
    step = (hi - lo) * 7.5 / width_pt  # one rotated 6-pt label, in time units
    top = ax.get_ylim()[1]
    prev = -float("inf")
    for t, name in sorted(marks):
        ax.axvline(t, color="grey", lw=0.5, alpha=0.6)
        x = max(t, prev + step)
        ax.text(x, top, name, rotation=90, fontsize=6, va="top", alpha=0.8)
        prev = x
