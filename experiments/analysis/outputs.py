"""What ``rmae analyze`` writes into DIR: the timeline (JSON, CSV), the detections, plots.

- ``timeline.csv``: one row per processed frame: t_s, seq, d_<muscle>, flagged, theta_est_<joint>,
  theta_<joint> (measured, when the log has it).
- ``timeline.json``: the same columns as arrays, plus the models and rupture states used.
- ``analysis.json``: detections (offline), the live detections of the log and how far apart they
  are in frames, the parameters used and what was skipped.
- ``detector_params.json``: the detector parameters used, to check them on another log
  (``rmae analyze other.mcap --detector-params DIR/detector_params.json``).
- ``d.png`` (d_j, the threshold, flags and verdicts over time) and ``theta.png`` (θ_est against
  the measured θ).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from experiments.analysis.rerun import Analysis
from experiments.reporting import save_figure, subplots, write_json
from schemas.robot import RobotSpec


def _fmt(x: float | None) -> str:
    return "" if x is None else f"{x:.6g}"


def write_csv(path: Path, a: Analysis, spec: RobotSpec) -> None:
    d_cols = [f"d_{m.name}" for m in spec.muscles]
    est_cols = [f"theta_est_{j}" for j in spec.joint_names]
    th_cols = [f"theta_{j}" for j in spec.joint_names]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s", "seq", *d_cols, "flagged", *est_cols, *th_cols])
        for k in range(len(a.seq)):
            none: list[float | None] = [None] * spec.D
            est = a.theta_est_rad[k] or none
            th = a.theta_rad[k] or none
            w.writerow(
                [f"{a.t_s(a.t_ns[k]):.6f}", a.seq[k], *(_fmt(x) for x in a.d[k]),
                 ";".join(str(n) for n in a.flagged[k]), *(_fmt(x) for x in est),
                 *(_fmt(x) for x in th)]
            )  # fmt: skip


def timeline_dict(a: Analysis, spec: RobotSpec) -> dict[str, Any]:
    return {
        "robot": a.robot,
        "muscles": [m.number for m in spec.muscles],
        "joints": list(spec.joint_names),
        "frames": a.frame_choice,
        "t_s": [round(a.t_s(t), 6) for t in a.t_ns],
        "seq": a.seq,
        "d": a.d,
        "flagged": a.flagged,
        "theta_est_rad": a.theta_est_rad,
        "theta_rad": a.theta_rad,
        "threshold": a.params.detect.c_thre,
        "models_used": a.models_used,
        "rupture_states": a.rupture_states,
    }


def plot_d(path: Path, a: Analysis, spec: RobotSpec) -> None:
    t = [a.t_s(x) for x in a.t_ns]
    fig, ax = subplots(figsize=(10, 4))
    for i, m in enumerate(spec.muscles):
        ax.plot(t, [row[i] for row in a.d], lw=0.8, label=f"d #{m.number}")
    ax.axhline(a.params.detect.c_thre, color="k", ls="--", lw=0.8, label="threshold")
    for det in a.detections():
        ax.axvline(det["t_s"], color="r", lw=0.8)
        label = ",".join(f"#{n}" for n in det["flagged"])
        ax.annotate(label, (det["t_s"], a.params.detect.c_thre), color="r", fontsize=8)
    for st in a.rupture_states:
        ax.axvline(st["t_s"], color="g", ls=":", lw=1.0)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("plant time [s]")
    ax.set_ylabel("d_j")
    ax.set_title(f"{a.robot}: anomaly scores (red: flags, green: rupture states)")
    ax.legend(loc="upper left", fontsize=8)
    save_figure(fig, path)


def plot_theta(path: Path, a: Analysis, spec: RobotSpec) -> None:
    fig, axes = subplots(spec.D, 1, figsize=(10, 2.2 * spec.D + 0.6), squeeze=False)
    for j, name in enumerate(spec.joint_names):
        ax = axes[j][0]
        est = [(a.t_s(t), e[j]) for t, e in zip(a.t_ns, a.theta_est_rad, strict=True) if e]
        meas = [(a.t_s(t), th[j]) for t, th in zip(a.t_ns, a.theta_rad, strict=True) if th]
        if meas:
            ax.plot(*zip(*meas, strict=True), lw=0.8, label="measured")
        if est:
            ax.plot(*zip(*est, strict=True), lw=0.8, label=f"θ_est ({a.params.method})")
        ax.set_ylabel(f"{name} [rad]")
        ax.legend(loc="upper left", fontsize=8)
    axes[-1][0].set_xlabel("plant time [s]")
    save_figure(fig, path)


def write_outputs(
    out: Path, a: Analysis, spec: RobotSpec, summary: dict[str, Any], plots: bool = True
) -> list[Path]:
    """Write every output into ``out``; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "timeline.csv", out / "timeline.json", out / "analysis.json",
             out / "detector_params.json"]  # fmt: skip
    write_csv(files[0], a, spec)
    write_json(files[1], timeline_dict(a, spec))
    write_json(files[2], summary, indent=2)
    write_json(files[3], a.params.as_dict(), indent=2)
    if plots:
        files += [out / "d.png", out / "theta.png"]
        plot_d(files[4], a, spec)
        plot_theta(files[5], a, spec)
    return files
