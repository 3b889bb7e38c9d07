"""What a scenario run leaves behind: DIR/summary.json, DIR/report.md and its plots.

summary.json has exactly the structure the project documents for ``rmae demo``::

    {"robot", "rupture": {"muscle", "injected", "verdict", "detected_at_s", "verified_at_s"},
     "timeline": [{"t_s", "service", "event", "detail"}], "rupture_state_version_seen",
     "rmse_control_rad": {"before_rupture", "after_rupture", "after_relearning"},
     "rmse_est_rad": {same keys}, "false_alarms_before_rupture"}

and beyond it "control_errors_rad" (each target's error per phase) and "eval_targets_rad" (those
targets' θ_ref, in the same order); "learner" (its sample counts at the end: learned after a
clean anomaly report, learned unchecked, dropped because their frame was flagged or over the
detector's gate, still waiting; updates; resets), null when the learner did not answer;
"controller" (``use_rupture`` and ``tension_bound`` from its status; null without one);
"detection", the margin: each muscle's highest d_j before the rupture and from it until the
first alarm, d_j at that alarm, how long after the rupture the cut muscle was flagged (by its
own alarm, or by a first one on a synergist found working), the threshold and the muscle numbers
in d's order. DIR/series.json holds the plotted traces (thinned to 20 Hz, except every anomaly
report in the 5 s after the rupture, drawn in anomaly_rupture.png).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from experiments.harness.plan import EVAL_PHASES
from schemas.messages import SnapshotList, Status

KEYS = EVAL_PHASES
LEARNER_COUNTS = (
    "samples",
    "samples_unchecked",
    "samples_dropped",
    "samples_gated",
    "samples_waiting",
    "updates",
    "resets",
)


def build_summary(
    runner: Any, statuses: dict[str, Status | None], snapshots: SnapshotList | None
) -> dict[str, Any]:
    rup = runner.plan.rupture
    events = [e.as_dict() for e in runner.timeline.sorted()]
    if snapshots is not None:
        for s in snapshots.snapshots:
            events.append(
                {
                    "t_s": round(runner.t_s(s.t_ns), 4),
                    "service": "model_store",
                    "event": "snapshot",
                    "detail": {
                        "snapshot_id": s.snapshot_id,
                        "model_version": s.model_version,
                        "reason": s.reason,
                        "r": s.r,
                    },
                }
            )
    events += _learning_events(runner)
    events += _service_events(runner, statuses)
    events.sort(key=lambda e: e["t_s"])
    seen = {name: (st.rupture_version if st is not None else None) for name, st in statuses.items()}
    return {
        "robot": runner.robot,
        "rupture": {
            "muscle": None if rup is None else rup.muscle,
            "injected": None if rup is None else rup.kind,
            "verdict": runner.verdict,
            "detected_at_s": _round(runner.detected_at_s),
            "verified_at_s": _round(runner.verified_at_s),
        },
        "timeline": events,
        "rupture_state_version_seen": seen,
        "rmse_control_rad": _rounded(runner.book.rmse("control", KEYS)),
        "rmse_est_rad": _rounded(runner.book.rmse("est", KEYS)),
        "control_errors_rad": runner.book.per_target(KEYS),
        "eval_targets_rad": _eval_targets(runner.plan),
        "false_alarms_before_rupture": runner.false_alarms,
        "learner": _learner_counts(statuses.get("learner")),
        "controller": _controller_setup(statuses.get("controller")),
        "detection": _detection(runner),
    }


def _eval_targets(plan: Any) -> list[list[float]]:
    """θ_ref [rad] of the evaluation targets, in the order driven (every evaluation phase
    drives the same ones)."""
    for phase in plan.phases:
        if phase.name in KEYS:
            return [[round(float(x), 4) for x in t.theta_ref_rad] for t in phase.targets]
    return []


def _detection(runner: Any) -> dict[str, Any]:
    """The detection margin: d_j's peaks per muscle (in ``muscles`` order) around the rupture."""
    spec = getattr(runner, "spec", None)
    return {
        "muscles": None if spec is None else list(spec.muscle_numbers),
        **runner.margin.as_dict(),
    }


def _controller_setup(status: Status | None) -> dict[str, Any] | None:
    """Which L_control the controller ran: r-aware or not, and its tension bound."""
    if status is None:
        return None
    return {k: status.detail.get(k) for k in ("use_rupture", "tension_bound")}


def _learner_counts(status: Status | None) -> dict[str, int] | None:
    if status is None:
        return None
    return {k: int(status.detail.get(k) or 0) for k in LEARNER_COUNTS}


def _learning_events(runner: Any) -> list[dict[str, Any]]:
    """One line per stretch of online learning: before the rupture and after the verdict."""
    cut = runner.verified_at_s if runner.verified_at_s is not None else float("inf")
    online = [(t, v) for t, v, origin in runner.model_versions if origin == "online" and v > 1]
    out = []
    for name, part in (
        ("online_learning", [x for x in online if x[0] < cut]),
        ("relearning", [x for x in online if x[0] >= cut]),
    ):
        if part:
            out.append(
                {
                    "t_s": round(part[-1][0], 4),
                    "service": "learner",
                    "event": name,
                    "detail": {
                        "updates": len(part),
                        "from_version": part[0][1],
                        "to_version": part[-1][1],
                        "since_s": round(part[0][0], 2),
                    },
                }
            )
    return out


def _service_events(runner: Any, statuses: dict[str, Status | None]) -> list[dict[str, Any]]:
    """Protocol steps a service keeps on its status (the verifier's authority and offsets)."""
    out = []
    for name, st in statuses.items():
        for e in [] if st is None else st.detail.get("events", []):
            out.append(
                {
                    "t_s": round(runner.t_s(int(e["t_ns"])), 4),
                    "service": name,
                    "event": e["event"],
                    "detail": e.get("detail", {}),
                }
            )
    return out


def _round(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(float(x), nd)


def _rounded(d: dict[str, float | None]) -> dict[str, float | None]:
    return {k: _round(v, 5) for k, v in d.items()}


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
    if after is not None and r.get("muscle") in muscles:
        d = after[muscles.index(r["muscle"])]
        when = "no alarm" if late is None else f"alarm {late:.2f} s after the rupture"
        parts.append(f"#{r['muscle']}'s d reached {d:.1f} by the first alarm, C = {c:g} ({when})")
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

    rows = [
        "Control error per evaluation target [rad]:",
        "",
        "| phase | " + " | ".join(head(k) for k in range(n)) + " |",
        "|---|" + "---|" * n,
    ]
    for phase, errs in per.items():
        cells = [f"{e:.3f}" for e in errs] + [""] * (n - len(errs))
        rows.append(f"| {phase} | " + " | ".join(cells) + " |")
    return [*rows, ""]


def write_outputs(out: Path, summary: dict[str, Any], series: Any, extra: dict[str, Any]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    # the plotted traces, for replotting or a closer look (20 Hz; every report after the rupture)
    (out / "series.json").write_text(json.dumps(dataclasses.asdict(series)))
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


def _plots(out: Path, summary: dict[str, Any], s: Any) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    paths = []
    marks = [
        (e["t_s"], e["event"])
        for e in summary["timeline"]
        if e["event"] in ("rupture_injected", "anomaly", "rupture_state")
        or e["event"].startswith("phase_")
    ]
    if s.t_s:
        fig, ax = plt.subplots(figsize=(11, 4))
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
        paths.append(_save(fig, out / "joints.png"))
    det = summary.get("detection") or {}
    numbers = det.get("muscles")
    c = det.get("threshold") or 30.0
    for name, t_s, d_rows, zoom in (
        ("anomaly.png", s.d_t_s, s.d, False),
        ("anomaly_rupture.png", s.cut_t_s, s.cut_d, True),
    ):
        if not t_s:
            continue
        fig, ax = plt.subplots(figsize=(11, 3))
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
            ax.set_title("every anomaly report after the rupture", fontsize=8)
        ax.legend(fontsize=7, ncol=5)
        paths.append(_save(fig, out / name))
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


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path
