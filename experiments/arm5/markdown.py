"""report.md of the arm5 experiment, from its aggregated results."""

from __future__ import annotations

from typing import Any

from experiments.elbow1 import CELLS
from experiments.reporting import md_table

SHORT = {
    "no_rupture_before_ol": "before OL",
    "no_rupture_after_ol": "after OL",
    "rupture_before_ol": "#9 broken, before OL",
    "rupture_after_ol_without_r": "after OL w/o r",
    "rupture_after_ol_with_r": "after OL w/ r",
}
NOTES = """## How it was run

- Twin: sim_plant's MuJoCo arm5 (5 joints, 10 muscles, wrapped routes) with the hidden effects
  above, sensor noise σ θ 1 mrad, f 0.3 N, l 0.05 mm, lock-step at 10 ms. The geometric model
  (straight lines, nominal description) knows none of the effects.
- Initial training from the geometric model: {init}.
- Online learning: the paper's parameters (N_online_thre 10, N_online_data 10, 10 batches of 10
  rows, 10 epochs), {ol} s of the paper's random motion per run (controller 2 s, rest 0.5 s,
  random tensions 1 s, rest 0.5 s); anchor row: {anchor}.
- Evaluation: {n_targets} random targets (the same for every cell of a seed), each sent over 3 s
  then 0.5 s of rest; RMSE_est over every frame, RMSE_control at the end of each rest. The
  paper repeats one motion 5 times; here each seed is its own twin noise, targets and training.
- #9 breaks with its motor current off (`motor_off`): the wire stays on and the joint
  back-drives the motor, so #9 reads ~0 N and a length that follows its route. Learning with r
  starts from an empty store (verdict (a) deletes it), learning without r keeps the intact
  run's samples (nothing was verified, so nothing was deleted).
- Detection: the detector built during the intact learning run, then, half way through a motion
  with the elbow bent to {bent} rad: #9's wire cut (a), #8's end point off by 57 mm (b), #9's
  motor off; the flagged muscles get the pull test in the verifier's order.
"""


def _cell(res: dict[str, Any], table: str, cell: str, m: str) -> str:
    if m not in res[table].get(cell, {}):
        return "–"
    s = res[table][cell][m]
    paper = res["paper"][table].get(cell, {}).get(m)
    return f"{s['mean']:.3f} ± {s['std']:.3f}" + (f" ({paper})" if paper is not None else "")


def _tables(res: dict[str, Any]) -> list[str]:
    header = ["", *(SHORT[c] for c in CELLS)]
    lines: list[str] = []
    for table, methods, title in (
        ("estimator", ("plain", "A", "A_prime"), "State estimator, RMSE_est^ave [rad]"),
        ("controller", ("without_r", "with_r"), "Controller, RMSE_control^ave [rad]"),
    ):
        rows = [[m, *(_cell(res, table, c, m) for c in CELLS)] for m in methods]
        lines += ["", f"### {title}", "", *md_table(header, rows)]
    return lines


def _detection(res: dict[str, Any]) -> list[str]:
    lines = [
        "",
        "## Detection and verification",
        "",
        f"- alarms during the intact learning run (frames, per seed): "
        f"{res['detection']['alarms_during_learning']}",
    ]
    for name, runs in res["detection"].items():
        if name == "alarms_during_learning":
            continue
        for k, d in enumerate(runs):
            reinit = (
                f", reading {d['reading_error_before_mm']:.1f} mm off before, re-initialised "
                f"to {d['reinit_error_mm']:.1f} mm off"
                if "reinit_error_mm" in d
                else ""
            )
            lines.append(
                f"- seed {k}, #{d['muscle']} {d['kind']}: detected {d['detected']} after "
                f"{d.get('time_to_detect_s', float('nan')):.2f} s, flagged "
                f"{d['flagged_muscles']}, verdicts {d['verdicts']}, peak tension in the pulls "
                f"{d['peak_tension_n']:.0f} N{reinit}"
            )
    return lines


def _peaks(res: dict[str, Any]) -> list[str]:
    lines = ["", "## Peak tensions of #8 and #9 [N] (the paper: 69 and 38, then 100 on #8)", ""]
    for k, p in enumerate(res["peak_tension_n"]):
        runs = ", ".join(f"{tag}: #8 {v['8']:.0f}, #9 {v['9']:.0f}" for tag, v in p.items())
        lines.append(f"- seed {k}: {runs}")
    return lines


def _corrected(res: dict[str, Any]) -> list[str]:
    gap = res.get("gap")
    if not gap:
        return ["", "## RMAE from the corrected twin", "", "Not run (`--quick` or `--no-gap`)."]
    found = "; ".join(
        f"{e['name']}" + (f" #{e['muscle']}" if "muscle" in e else "")
        + (f" {e['where']}" if "where" in e else "")
        + " " + ", ".join(f"{k} {v:.3g}" for k, v in e["params"].items())
        for e in gap["found"]
    )  # fmt: skip
    lines = [
        "",
        "## RMAE from the corrected twin",
        "",
        f"`rmae gap find` on one recording of the hidden effects ({gap['source']}): verdict "
        f"{gap['verdict']}, held-out χ²/N {gap['held_out_gap_before']:.3g} → "
        f"{gap['held_out_gap_after']:.3g}. Found: {found or 'nothing'}.",
        "Initial training from the corrected twin's frames; otherwise the same protocol.",
    ]
    ct = res.get("corrected_twin")
    if ct:
        lines += _tables({**ct, "paper": {"estimator": {}, "controller": {}}})
        lines += ["", "Orderings (per seed): " + _ordering_text(ct["orderings"])]
    return lines


def _ordering_text(orderings: dict[str, list[bool]]) -> str:
    return "; ".join(f"{name} {sum(ok)}/{len(ok)}" for name, ok in orderings.items())


def markdown(res: dict[str, Any], n: int) -> str:
    hidden = "; ".join(
        f"{e['name']}" + (f" #{e['muscle']}" if "muscle" in e else "") + " "
        + ", ".join(f"{k} {v:g}" for k, v in e.items() if k not in ("name", "muscle"))
        for e in res["hidden_effects"]
    )  # fmt: skip
    cfg = res["config"]
    lines = [
        f"# arm5: the paper's arm experiments ({n} seeds{', quick' if res['quick'] else ''})",
        "",
        (
            "Written from the seeds a run cut short left in partial/ (`--report-only`)."
            if res.get("from_partial")
            else f"Wall time {res['elapsed_s']:.0f} s."
        )
        + " Mean ± std over seeds, the paper's number in brackets.",
        "",
        f"Hidden effects (the twin has them, the geometric model does not): {hidden}.",
        "",
        "## RMAE from the geometric model (as in the paper)",
        *_tables(res),
        "",
        "Orderings (per seed): " + _ordering_text(res["orderings"]),
        *_detection(res),
        *_peaks(res),
        *_corrected(res),
        "",
        "Plots: learning_curve.png, errors.png.",
        "",
        NOTES.format(
            init=cfg["init"],
            ol=f"{cfg['ol_duration_s']:g}",
            anchor=res["anchor"]["kind"],
            n_targets=cfg["n_targets"],
            bent=f"{cfg['detect_elbow_rad']:g}",
        ),
    ]
    return "\n".join(lines) + "\n"
