"""The box experiment's outputs: box.json, report.md, the tilt plot and the rendered strips.

``box.json`` holds one entry per run (without its traces, which go to ``traces.json``) and the
success rates per arm. ``tilt.png`` draws the box's tilt through the task after the cut, every
run, both arms; ``cut_muscle.png`` what the latest model predicts of #9's length and tension
beside its readings, and the arm's joint error at the end of every target; ``strip_on.png`` and
``strip_off.png`` render the key moments of the first seed of each arm (MuJoCo offscreen).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from experiments.box import task
from experiments.reporting import md_table, save_figure, subplots, write_json

ARM = {True: "on", False: "off"}


def geometry() -> dict[str, Any]:
    return {
        "robot": "arm5",
        "box_width_m": task.BOX_WIDTH_M,
        "payload_kg": task.PAYLOAD_KG,
        "payload_at": "a point mass at the forearm's tip (0.26 m from the elbow; the twin's "
        "payload_mass on the last body), on from the take to the put-down or the drop",
        "drop_tilt_deg": task.DROP_TILT_DEG,
        "drop_horizontal_cm": 100.0 * task.DROP_HORIZONTAL_M,
        "grasp_rad": list(task.GRASP),
        "waypoints_rad": {name: list(th) for name, th in task.WAYPOINTS},
        "move_s": task.MOVE_S,
        "cut": f"#{task.CUT_MUSCLE} (a), at rest at the grasp posture before the box is taken",
    }


def build_doc(
    runs: list[dict[str, Any]],
    quick: bool,
    wall_s: float,
    phases: dict[str, float],
    geom: dict[str, Any] | None = None,
) -> dict[str, Any]:
    summary: dict[str, Any] = {}
    for v in (True, False):
        mine = [r for r in runs if r["verify"] is v]
        if not mine:
            continue
        summary[f"verify_{ARM[v]}"] = {
            "runs": len(mine),
            "success": sum(r["success"] for r in mine),
            "success_rate": round(sum(r["success"] for r in mine) / len(mine), 3),
            "intact_success": sum(r["intact"]["success"] for r in mine),
            "verdicts": [_verdict(r) for r in mine],
        }
    slim = [{**{k: v for k, v in r.items() if k != "traces"}, "diagnostics": diagnostics(r)}
            for r in runs]  # fmt: skip
    return {
        "quick": quick,
        "geometry": geom or geometry(),
        "phases_s": phases,
        "n_thre": 2,
        "runs": slim,
        "summary": summary,
        "wall_s": round(wall_s, 1),
    }


def diagnostics(run: dict[str, Any]) -> dict[str, Any]:
    """#9's prediction error and the arm's joint error in three spans: the 20 s before the cut,
    the first 20 s after it and the 20 s before the box task after it."""
    t_cut, t_box = run["t_cut_s"], run["after_cut"]["held_s"][0]
    spans = {"before_cut": (t_cut - 20.0, t_cut), "after_cut": (t_cut + 1.0, t_cut + 21.0),
             "before_second_task": (t_box - 20.0, t_box)}  # fmt: skip
    out: dict[str, Any] = {}
    for name, (a, b) in spans.items():
        cm = [e for e in run["traces"]["cut_muscle"] if a <= e["t_s"] < b and "l_pred_mm" in e]
        je = [err for t, err in run["traces"]["joint_error"] if a <= t < b]
        out[name] = {
            "l9_pred_minus_read_mm": _mean([e["l_pred_mm"] - e["l_mm"] for e in cm]),
            "f9_pred_n": _mean([e["f_pred_n"] for e in cm]),
            "f9_read_n": _mean([e["f_n"] for e in cm]),
            "joint_error_rad": _mean(je),
        }
    return out


def _mean(xs: list[float]) -> float | None:
    return round(float(np.mean(xs)), 3) if xs else None


def _verdict(run: dict[str, Any]) -> str | None:
    states = run["rupture_states"]
    return states[-1]["states"][task.CUT_MUSCLE - 1] if states else None


def write_outputs(
    out: Path, doc: dict[str, Any], runs: list[dict[str, Any]], render: bool = True
) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "box.json", doc, indent=1)
    write_json(out / "traces.json", [{"seed": r["seed"], "verify": r["verify"],
                                      **r["traces"]} for r in runs])  # fmt: skip
    _tilt_plot(out / "tilt.png", runs)
    _cut_muscle_plot(out / "cut_muscle.png", runs)
    strips = []
    if render:
        for v in (True, False):
            first = next((r for r in runs if r["verify"] is v), None)
            if first is not None:
                strips.append(_strip(out / f"strip_{ARM[v]}.png", first))
    (out / "report.md").write_text("\n".join(markdown(doc, [s for s in strips if s])) + "\n")


def _tilt_plot(path: Path, runs: list[dict[str, Any]]) -> None:
    fig, ax = subplots(1, 1, figsize=(8, 3.6))
    for r in runs:
        tr = r["traces"]["tilt"].get("box_after_cut", [])
        if not tr:
            continue
        t0 = r["after_cut"]["held_s"][0]
        color = "C0" if r["verify"] else "C3"
        label = f"verify {ARM[r['verify']]}" if r["seed"] == 0 else None
        ax.plot([t - t0 for t, _, _ in tr], [a for _, a, _ in tr], color=color, lw=1, label=label)
    for s in (-1, 1):
        ax.axhline(s * task.DROP_TILT_DEG, color="k", lw=0.8, ls=":")
    ax.set_xlabel("time into the box task after the cut [s]")
    ax.set_ylabel("box tilt [deg]")
    ax.set_title("the box's tilt, every seed (dotted: the drop at 10°)", fontsize=9)
    ax.legend(fontsize=8)
    save_figure(fig, path)


def _cut_muscle_plot(path: Path, runs: list[dict[str, Any]]) -> None:
    fig, axes = subplots(3, 1, figsize=(8, 7.5), sharex=True)
    for r in runs:
        color = "C0" if r["verify"] else "C3"
        arm = ARM[r["verify"]] if r["seed"] == 0 else None

        def lab(s: str, arm: str | None = arm) -> str | None:
            return None if arm is None else f"{s}, verify {arm}"

        cm = [e for e in r["traces"]["cut_muscle"] if "l_pred_mm" in e]
        t = [e["t_s"] for e in cm]
        axes[0].plot(t, [e["l_pred_mm"] - e["l_mm"] for e in cm], color=color, lw=1,
                     label=lab("predicted − read"))  # fmt: skip
        axes[1].plot(t, [e["f_pred_n"] for e in cm], color=color, lw=1, label=lab("predicted"))
        axes[1].plot(t, [e["f_n"] for e in cm], color=color, lw=0.6, ls=":", label=lab("read"))
        je = r["traces"]["joint_error"]
        axes[2].plot([a for a, _ in je], [b for _, b in je], color=color, lw=0.8, marker=".",
                     ms=2, label=lab("‖θ_ref − θ‖"))  # fmt: skip
        for ax in axes:
            ax.axvline(r["t_cut_s"], color="k", lw=0.6, ls="--")
    axes[0].set_ylabel(f"#{task.CUT_MUSCLE} length [mm]")
    axes[1].set_ylabel(f"#{task.CUT_MUSCLE} tension [N]")
    axes[2].set_ylabel("joint error at a target's end [rad]")
    axes[2].set_xlabel("plant time [s] (dashed: the cut)")
    for ax in axes:
        ax.legend(fontsize=7, loc="upper left")
    save_figure(fig, path)


def moments(run: dict[str, Any]) -> list[tuple[str, float]]:
    """The strip's moments: the box held, just after the cut, resumed, dropped or placed."""
    intact, after = run["intact"], run["after_cut"]
    end = after["t_drop_s"] if after["t_drop_s"] is not None else after["held_s"][1] - 0.1
    return [
        ("box held (intact)", (intact["held_s"][0] + intact["held_s"][1]) / 2),
        (f"#{task.CUT_MUSCLE} cut", run["t_cut_s"] + 2.0),
        ("box task resumed", after["held_s"][0] + 0.5),
        ("dropped" if after["t_drop_s"] is not None else "placed", end),
    ]


def _strip(path: Path, run: dict[str, Any]) -> Path | None:
    from schemas.robots import load_robot
    from sim_plant.render import RenderError, render_image

    spec = load_robot("arm5")
    theta = run["traces"]["theta"]
    times = np.array([t for t, _ in theta])
    shots = moments(run)
    fig, axes = subplots(1, len(shots), figsize=(3.2 * len(shots), 3.2), squeeze=False)
    try:
        for ax, (label, t) in zip(axes[0], shots, strict=True):
            k = int(np.argmin(np.abs(times - t)))
            ax.imshow(render_image(spec, np.asarray(theta[k][1]), width=320, height=320))
            ax.set_title(f"{label}\nt = {theta[k][0]:.1f} s", fontsize=8)
            ax.axis("off")
    except RenderError as exc:
        print(f"no strip: {exc}")
        return None
    fig.suptitle(f"seed {run['seed']}, verify {ARM[run['verify']]}", fontsize=9)
    save_figure(fig, path)
    return path


def markdown(doc: dict[str, Any], strips: list[Path]) -> list[str]:
    g = doc["geometry"]
    lines = [
        f"# The box task on arm5{' (quick)' if doc['quick'] else ''}",
        "",
        f"The left hand holds its side of a box {g['box_width_m']} m wide: {g['payload_kg']} kg, "
        f"{g['payload_at']}. The right hand follows the plan exactly. Dropped when the tilt "
        f"atan(Δh / w) passes {g['drop_tilt_deg']}° or the hand's horizontal error passes "
        f"{g['drop_horizontal_cm']:.0f} cm at any frame of the held window.",
        "",
        f"Grasp {g['grasp_rad']} rad; waypoints {g['waypoints_rad']} (S-p, S-r, S-y, E-p, E-y), "
        f"each over {g['move_s']} s. Cut: {g['cut']}. Phases {doc['phases_s']} (plant s), "
        f"N_thre = {doc['n_thre']}. {doc['wall_s']:.0f} s wall in all.",
        "",
    ]
    for arm, s in doc["summary"].items():
        lines.append(
            f"- {arm}: the box task after the cut succeeded in {s['success']} of {s['runs']} "
            f"(intact: {s['intact_success']} of {s['runs']}); #9's verdicts {s['verdicts']}"
        )
    lines += ["", *md_table(
        ["seed", "verify", "intact", "after cut", "max tilt [°]", "max horiz. [cm]",
         "drop at [s into task]", "wall [s]"],
        [[str(r["seed"]), ARM[r["verify"]], "ok" if r["intact"]["success"] else "dropped",
          "ok" if r["success"] else "dropped", f"{r['max_tilt_deg']:.2f}",
          f"{r['max_horizontal_cm']:.2f}",
          "-" if r["after_cut"]["t_drop_into_task_s"] is None
          else f"{r['after_cut']['t_drop_into_task_s']:.2f}", f"{r['wall_s']:.0f}"]
         for r in doc["runs"]],
    )]  # fmt: skip
    lines += ["", "What the latest model makes of #9, and the arm's joint error at the end of each "
              "target (means over 20 s before the cut, the 20 s after it, and the 20 s before the "
              "second task; l: h_dec,l(h_enc,i(θ, f)) − reading, f: h_dec,f(h_enc,iii(θ, l))):",
              ""]  # fmt: skip
    spans = ("before_cut", "after_cut", "before_second_task")
    lines += md_table(
        ["seed", "verify", *(f"{k} {s}" for s in ("l9 err [mm]", "f9 pred [N]", "θ err [rad]")
                             for k in ("before", "after", "2nd"))],
        [[str(r["seed"]), ARM[r["verify"]],
          *(_fmt(r["diagnostics"][sp][key]) for key in
            ("l9_pred_minus_read_mm", "f9_pred_n", "joint_error_rad") for sp in spans)]
         for r in doc["runs"]],
    )  # fmt: skip
    lines += ["", "![tilt](tilt.png)", "", "![#9 and the joint error](cut_muscle.png)"]
    lines += [f"\n![{p.stem}]({p.name})" for p in strips]
    return lines


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def rewrite(out: Path, render: bool = True) -> dict[str, Any]:
    """DIR's outputs again from its box.json and traces.json (a report changed, or the strips)."""
    import json

    doc = json.loads((out / "box.json").read_text())
    traces = json.loads((out / "traces.json").read_text())
    runs = []
    for r, tr in zip(doc["runs"], traces, strict=True):
        assert (r["seed"], r["verify"]) == (tr["seed"], tr["verify"])
        runs.append({**r, "traces": {k: v for k, v in tr.items() if k not in ("seed", "verify")}})
    doc = build_doc(runs, doc["quick"], doc["wall_s"], doc["phases_s"], doc["geometry"])
    write_outputs(out, doc, runs, render=render)
    return doc
