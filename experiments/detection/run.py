"""``rmae experiment detection``: the detection matrix on the running system, and its report.

The launcher starts the real services (lock-step by default) in a state folder under DIR; an
intact period counts false alarms from a cold start, then the cells cut, verify and repair in
turn. Writes ``detection.json`` (``cells``, ``false_alarm_runs``), ``report.md`` and
``cuts.png`` (the cut muscle's d_j and tension, the guard's signal, around every cut).
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path
from typing import Any

from experiments.detection.driver import WHENS, Cell, DetectionDriver
from experiments.harness.driver import SERVICES, ScenarioSettings
from experiments.reporting import md_table, save_figure, subplots, write_json
from robot.guard import ALARM_FRAMES, LOW_FRAC
from schemas.messages import Status
from schemas.robots import load_robot

# muscles and states of the matrix, per robot (the issue's: elbow1 #2 (a)/(b); arm5 #9 (a) and
# a dead motor, #8 (b), #2 (a))
MATRIX: dict[str, list[tuple[int, str]]] = {
    "elbow1": [(2, "a"), (2, "b")],
    "arm5": [(9, "a"), (9, "motor_off"), (8, "b"), (2, "a")],
}
QUICK_WHENS = ("ready_1s", "warmup", "built")


class DetectionFailedError(RuntimeError):
    """The system did not come up, or the matrix did not finish in time."""


def plan_cells(
    robot: str, quick: bool, mode: str, whens: tuple[str, ...] | None = None
) -> list[Cell]:
    """Every cut time × every muscle/state pair (quick: three cut times, two pairs; ``whens``
    picks the cut times); a relearning cell always follows another cell's repair."""
    whens = whens or (QUICK_WHENS if quick else WHENS)
    unknown = sorted(set(whens) - set(WHENS))
    if unknown:
        raise ValueError(f"unknown cut times {unknown}; known: {list(WHENS)}")
    pairs = MATRIX[robot][:2] if quick else MATRIX[robot]
    return [Cell(m, k, w, mode) for w in whens for m, k in pairs]  # type: ignore[arg-type]


def run_detection(
    robot: str,
    out: Path,
    quick: bool = False,
    lockstep: bool = True,
    seed: int = 0,
    intact_min: float | None = None,
    echo: Any = print,
    whens: tuple[str, ...] | None = None,
) -> dict[str, Any]:
    from launcher.core import Launcher

    load_robot(robot)  # a clear error for an unknown robot before anything starts
    mode = "lockstep" if lockstep else "realtime"
    cells = plan_cells(robot, quick, mode, whens)
    intact_s = 60.0 * (intact_min if intact_min is not None else (1.0 if quick else 30.0))
    # the quick variant builds a smaller anomaly model (20 samples, not the paper's 50) so that
    # its warm-up cells come sooner; the full matrix runs the paper's detector
    env = {"RMAE_DETECTOR_MIN_SAMPLES": "20", "RMAE_DETECTOR_N_DATA": "20"} if quick else {}
    if quick:
        env["RMAE_LEARNER_INIT_EPOCHS"] = "30"
    out.mkdir(parents=True, exist_ok=True)
    state = out / "state"
    if state.exists():
        shutil.rmtree(state)
    t_wall = time.monotonic()
    with (out / "services.log").open("w") as log_file:
        launcher = Launcher(
            profile="sim", lockstep=lockstep, robot=robot, env=env, state_dir=state,
            log=log_file, color=False, secure=True, credentials_dir=state / "credentials",
        )  # fmt: skip
        echo(f"detection matrix on {robot} ({mode}): {len(cells)} cells after {intact_s:.0f} s")
        with launcher:
            if launcher.wait_alive(list(SERVICES), robot=robot, timeout_s=90.0):
                raise DetectionFailedError("services not alive after 90 s")
            settings = ScenarioSettings(robot=robot, **launcher.client_settings("scenario"))
            with DetectionDriver(settings, cells, intact_s, seed=seed) as driver:
                _wait_model(driver, 300.0)
                echo(f"system ready after {time.monotonic() - t_wall:.0f} s")
                driver.start()
                limit = time.monotonic() + 600.0 + 4.0 * intact_s + 120.0 * len(cells)
                last = -2
                while not driver.done.wait(0.2):
                    launcher.check()
                    if driver.restart_wanted is not None:
                        _restart(launcher, driver, robot, echo)
                    if driver.k != last:
                        last = driver.k
                        if 0 <= last < len(cells):
                            c = cells[last]
                            echo(f"  cell {last + 1}/{len(cells)}: #{c.muscle} {c.kind} @ {c.when}")
                    if time.monotonic() > limit:
                        raise DetectionFailedError("the matrix did not finish in time")
                doc = _document(robot, quick, driver, intact_s, time.monotonic() - t_wall, env)
    _write(out, doc, driver)
    echo(_summary_text(doc))
    return doc


def _restart(launcher: Any, driver: DetectionDriver, robot: str, echo: Any) -> None:
    """SIGKILL one service and start it again; the driver cuts 2 s of plant time after it
    answers (the learner: once it has its model back from the model-store)."""
    name, driver.restart_wanted = driver.restart_wanted, None
    assert name is not None
    t0 = time.monotonic()
    code = launcher.kill(name)
    launcher.restart(name)
    if launcher.wait_alive([name], robot=robot, timeout_s=60.0):
        raise DetectionFailedError(f"{name} not alive 60 s after its restart")
    if name == "learner":
        _wait_model(driver, 60.0)
    echo(f"    {name} killed (exit {code}) and back in {time.monotonic() - t0:.1f} s")
    driver.restarted.set()


def _wait_model(driver: DetectionDriver, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            st = driver.request("learner", "status", None, Status, timeout_s=2.0)
            if st.model_version is not None:
                return
        except Exception:
            pass
        time.sleep(0.5)
    raise DetectionFailedError(f"no model within {timeout_s:.0f} s")


def _document(
    robot: str,
    quick: bool,
    driver: DetectionDriver,
    intact_s: float,
    wall_s: float,
    env: dict[str, str],
) -> dict[str, Any]:
    intact = [a for a in driver.alarms if a["cell"] == -1]
    return {
        "robot": robot,
        "quick": quick,
        "guard": {
            "low_frac_of_f_bias": LOW_FRAC,
            "alarm_frames": ALARM_FRAMES,
            "f_low_n": LOW_FRAC * load_robot(robot).control.f_bias_n,
        },
        "settings": env,
        "cells": [c.result() for c in driver.cells],
        "false_alarm_runs": [
            {
                "robot": robot,
                "minutes": round(intact_s / 60.0, 2),
                "alarms": len(intact),
                "cleared_c": driver.intact_verdicts.get("c", 0),
                "false_verdicts": driver.intact_verdicts.get("a", 0)
                + driver.intact_verdicts.get("b", 0),
                "alarm_events": intact,
            }
        ],
        "repair_busy_retries": driver.busy_retries,
        "wall_s": round(wall_s, 1),
        "plant_s": round(driver.t_s, 1),
    }


def _write(out: Path, doc: dict[str, Any], driver: DetectionDriver) -> None:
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
            c["when"],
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
    lines += ["", "False alarms in the intact period from a cold start:", ""]
    lines += md_table(
        ["robot", "minutes", "alarms", "cleared (c)"],
        [[r["robot"], str(r["minutes"]), str(r["alarms"]), str(r["cleared_c"])]
         for r in doc["false_alarm_runs"]],
    )  # fmt: skip
    lines += ["", "![the cut muscle's d_j and tension around every cut](cuts.png)"]
    return lines


def _summary_text(doc: dict[str, Any]) -> str:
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
        f"{fa['alarms']}"
    )
