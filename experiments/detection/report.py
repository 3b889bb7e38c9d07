"""The detection matrix's report: ``detection.json``, ``report.md`` and ``cuts.png`` (the cut
muscle's d_j and tension, the guard's signal, around every cut), and its one-line summary."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from experiments.detection.driver import DetectionDriver
from experiments.reporting import md_table, save_figure, subplots, write_json


def write_report(out: Path, doc: dict[str, Any], driver: DetectionDriver) -> None:
    write_json(out / "detection.json", doc, indent=1)
    cells = driver.cells
    if cells:
        fig, axes = subplots(len(cells), 1, figsize=(8, 1.9 * len(cells)), squeeze=False)
        for k, (cell, ax) in enumerate(zip(cells, axes[:, 0], strict=True)):
            t0 = cell.injected_t_s or 0.0
            d = driver.d_trace.get(k, [])
            f = driver.f_trace.get(k, [])
            if d:
                ax.plot([t - t0 for t, _ in d], [v for _, v in d], label="d_j (model)")
            ax.axhline(30.0, color="C0", lw=0.8, ls=":")
            ax2 = ax.twinx()
            if f:
                ax2.plot(
                    [t - t0 for t, _ in f], [v for _, v in f], color="C1", label="tension (guard)"
                )
            ax2.axhline(doc["guard"]["f_low_n"], color="C1", lw=0.8, ls=":")
            if k == 0:
                ax.legend(loc="upper left", fontsize=7)
                ax2.legend(loc="upper right", fontsize=7)
            if cell.detected_t_s is not None:
                ax.axvline(cell.detected_t_s - t0, color="red", lw=1.0)
            ax.set_title(
                f"#{cell.muscle} {cell.kind} @ {cell.when}: verdict {cell.verdict}, "
                f"raised by {cell.raised_by or '-'}",
                fontsize=9,
            )
            ax.set_xlabel("plant time after the cut [s]")
            ax.set_ylabel("d_j")
            ax2.set_ylabel("tension [N]")
        save_figure(fig, out / "cuts.png")
    (out / "report.md").write_text("\n".join(_markdown(doc)) + "\n")


def _markdown(doc: dict[str, Any]) -> list[str]:
    lines = [
        f"# Detection matrix: {doc['robot']}{' (quick)' if doc['quick'] else ''}",
        "",
        f"Plant {doc['plant_s']} s in {doc['wall_s']} s wall. The guard raises a muscle whose "
        f"tension stays under {doc['guard']['low_frac_of_f_bias']} · f_bias for "
        f"{doc['guard']['alarm_frames']} frames; the model detector raises d_j > C = 30.",
        "",
    ]
    rows = [
        [
            f"#{c['muscle']}",
            c["kind"],
            c["when"] + "".join(f", {j} at {a:g} rad" for j, a in (c.get("bend") or {}).items()),
            c["mode"],
            "yes" if c["detected"] else "no",
            "" if c["latency_s"] is None else f"{c['latency_s']:.2f}",
            str(c["verdict"]),
            c["raised_by"] or "-",
            "yes" if c["versions_ok"] else "no",
            str(c["learned_without_r"]),
            "" if c["reinit_error_mm"] is None else f"{c['reinit_error_mm']:.1f}",
        ]
        for c in doc["cells"]
    ]
    lines += md_table(
        ["muscle", "kind", "when", "mode", "detected", "latency [s]", "verdict", "raised by",
         "versions ok", "learned w/o r", "re-init error [mm]"],
        rows,
    )  # fmt: skip
    failed = [(k, c) for k, c in enumerate(doc["cells"], 1) if c.get("error")]
    if failed:
        lines += ["", "Cells that did not run to a verdict:", ""]
        lines += [f"- cell {k} (#{c['muscle']} {c['kind']} @ {c['when']}): {c['error']}"
                  f"{_bend_note(c)}" for k, c in failed]  # fmt: skip
    lines += ["", "False alarms in the intact period from a cold start:", ""]
    lines += md_table(
        ["robot", "minutes", "mode", "hidden effects", "CPU hog", "alarms", "cleared (c)",
         "false verdicts"],
        [[r["robot"], str(r["minutes"]), r["mode"], _yes(r["hidden_effects"]), _yes(r["cpu_hog"]),
          str(r["alarms"]), str(r["cleared_c"]), str(r["false_verdicts"])]
         for r in doc["false_alarm_runs"]],
    )  # fmt: skip
    events = doc.get("settle_events", [])
    if events:
        lines += [
            "",
            "Intact muscles under the guard's floor within 5 s after a repair or a (b) "
            "verdict (the guard settles for 2 s; muscle: last time under it [s]):",
            "",
        ]
        lines += md_table(
            ["after", "cell", "muscle", "under the floor until", "wound in [mm]"],
            [[e["after"], str(e["cell"] + 1), f"#{e['muscle']}",
              ", ".join(f"#{m}: {t:.2f}" for m, t in e["low_until_s"].items()) or "none",
              ", ".join(f"#{m}: {w:.1f}" for m, w in (e.get("wound_mm") or {}).items()) or "-"]
             for e in events],
        )  # fmt: skip
    if doc["cells"]:
        lines += ["", "![the cut muscle's d_j and tension around every cut](cuts.png)"]
    return lines


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


def summary_text(doc: dict[str, Any]) -> str:
    cells = doc["cells"]
    ok = [
        c for c in cells
        if c["detected"] and (c["latency_s"] or 99) <= 2.0 and c["versions_ok"]
        and c["verdict"] == ("b" if c["kind"] == "b" else "a") and not c["learned_without_r"]
    ]  # fmt: skip
    fa = doc["false_alarm_runs"][0]
    return (
        f"{len(ok)} of {len(cells)} cells detected within 2 s, with the right verdict and every "
        f"service on the new rupture state; false alarms in {fa['minutes']} min intact: "
        f"{fa['alarms']} ({fa['cleared_c']} cleared as (c), {fa['false_verdicts']} false verdicts)"
    )


def _bend_note(cell: dict[str, Any]) -> str:
    """How near a cell that waits for bent joints came to them, if it never cut."""
    closest = cell.get("bend_closest_rad")
    if not cell.get("bend") or closest is None or cell.get("injected_t_s") is not None:
        return ""
    return f" (its bent joints came within {closest:.2f} rad of {cell['bend']})"
