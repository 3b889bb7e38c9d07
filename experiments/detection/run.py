"""``rmae experiment detection``: the detection matrix on the running system, and its report.

The launcher starts the real services (lock-step by default) in a state folder under DIR; an
intact period counts false alarms from a cold start, then the cells cut, verify and repair in
turn. Writes ``detection.json`` (``cells``, ``false_alarm_runs``), ``report.md`` and
``cuts.png`` (the cut muscle's d_j and tension, the guard's signal, around every cut).
"""

from __future__ import annotations

import shutil
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from experiments.detection.cells import EXTRA_WHENS, WHENS, Cell
from experiments.detection.conditions import cpu_hog
from experiments.detection.driver import DetectionDriver
from experiments.detection.report import summary_text, write_report
from experiments.harness.driver import SERVICES, ScenarioSettings
from experiments.harness.emulated import emulated_robot
from robot.guard import ALARM_FRAMES, LOW_FRAC
from schemas.messages import Status
from schemas.robots import load_robot

# muscles and states of the matrix, per robot (the issue's: elbow1 #2 (a)/(b); arm5 #9 (a) and
# a dead motor, #8 (b), #2 (a))
MATRIX: dict[str, list[tuple[int, str]]] = {
    "elbow1": [(2, "a"), (2, "b")],
    "arm5": [(9, "a"), (9, "motor_off"), (8, "b"), (2, "a")],
}
# the paper's #8 case: its end point taken off with the elbow bent (the arm5 experiment's 1.4 rad)
BEND: dict[tuple[str, int, str], dict[str, float]] = {("arm5", 8, "b"): {"E-p": 1.4}}
QUICK_WHENS = ("ready_1s", "warmup", "built")
KINDS = ("a", "b", "motor_off")


class DetectionFailedError(RuntimeError):
    """The system did not come up, or the matrix did not finish in time."""


def parse_cut(text: str) -> tuple[int, str]:
    """``8:b`` → (8, "b"): a muscle number and a rupture kind (a, b or motor_off)."""
    number, sep, kind = text.partition(":")
    if not sep or not number.isdigit() or kind not in KINDS:
        raise ValueError(f"{text!r} is not MUSCLE:KIND with KIND one of {list(KINDS)}")
    return int(number), kind


def plan_cells(
    robot: str,
    quick: bool,
    mode: str,
    whens: tuple[str, ...] | None = None,
    cuts: tuple[str, ...] | None = None,
) -> list[Cell]:
    """Every cut time × every muscle/state pair (quick: three cut times, two pairs; ``whens``
    picks the cut times, ``cuts`` the pairs, ``M:K``); a relearning cell always follows another
    cell's repair."""
    whens = whens or (QUICK_WHENS if quick else WHENS)
    unknown = sorted(set(whens) - set(WHENS + EXTRA_WHENS))
    if unknown:
        raise ValueError(f"unknown cut times {unknown}; known: {list(WHENS + EXTRA_WHENS)}")
    if whens[0] in ("relearning", "settling"):
        raise ValueError(f"{whens[0]} follows a repair: another cut time must come first")
    if cuts:
        pairs = [parse_cut(c) for c in cuts]
        numbers = load_robot(robot).muscle_numbers
        wrong = [m for m, _ in pairs if m not in numbers]
        if wrong:
            raise ValueError(f"{robot} has muscles {numbers}, not {wrong}")
    else:
        pairs = MATRIX[robot][:2] if quick else MATRIX[robot]
    return [
        Cell(m, k, w, mode, bend=dict(BEND.get((robot, m, k), {})))  # type: ignore[arg-type]
        for w in whens
        for m, k in pairs
    ]


def run_detection(
    robot: str,
    out: Path,
    quick: bool = False,
    lockstep: bool = True,
    seed: int = 0,
    intact_min: float | None = None,
    echo: Any = print,
    whens: tuple[str, ...] | None = None,
    cuts: tuple[str, ...] | None = None,
    hidden_effects: bool = False,
    hog: bool = False,
    intact_only: bool = False,
) -> dict[str, Any]:
    """The intact period, then the cells (none with ``intact_only``); ``hidden_effects`` runs
    the robot behind the ROS 2 emulator with friction and noise (intact only: it has no
    repair), ``hog`` keeps every core busy meanwhile (``conditions``)."""
    load_robot(robot)  # a clear error for an unknown robot before anything starts
    if hidden_effects and not intact_only:
        raise ValueError("hidden effects run intact only: the emulated robot has no repair")
    mode = "lockstep" if lockstep else "realtime"
    cells = [] if intact_only else plan_cells(robot, quick, mode, whens, cuts)
    conditions = {"mode": mode, "hidden_effects": hidden_effects, "cpu_hog": hog}
    with ExitStack() as stack:
        side = {"profile": "sim", "env": {}}
        if hidden_effects:
            side = stack.enter_context(emulated_robot(robot, lockstep, seed))
        if hog:
            stack.enter_context(cpu_hog())
        return _run(robot, out, quick, lockstep, seed, intact_min, echo, cells, side, conditions)


def _run(
    robot: str,
    out: Path,
    quick: bool,
    lockstep: bool,
    seed: int,
    intact_min: float | None,
    echo: Any,
    cells: list[Cell],
    side: dict[str, Any],
    conditions: dict[str, Any],
) -> dict[str, Any]:
    from launcher.core import Launcher

    mode = conditions["mode"]
    intact_s = 60.0 * (intact_min if intact_min is not None else (1.0 if quick else 30.0))
    # the quick variant builds a smaller anomaly model (20 samples, not the paper's 50) so that
    # its warm-up cells come sooner; the full matrix runs the paper's detector
    env = {"RMAE_DETECTOR_MIN_SAMPLES": "20", "RMAE_DETECTOR_N_DATA": "20"} if quick else {}
    if quick:
        env["RMAE_LEARNER_INIT_EPOCHS"] = "30"
    settings_env = dict(env)
    env.update(side["env"])
    out.mkdir(parents=True, exist_ok=True)
    state = out / "state"
    if state.exists():
        shutil.rmtree(state)
    t_wall = time.monotonic()
    with (out / "services.log").open("w") as log_file:
        launcher = Launcher(
            profile=side["profile"], lockstep=lockstep, robot=robot, env=env, state_dir=state,
            log=log_file, color=False, secure=True, credentials_dir=state / "credentials",
        )  # fmt: skip
        echo(
            f"detection matrix on {robot} ({mode}{_extras(conditions)}): {len(cells)} cells "
            f"after {intact_s:.0f} s intact"
        )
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
                wall_s = time.monotonic() - t_wall
                doc = _document(robot, quick, driver, intact_s, wall_s, settings_env, conditions)
    write_report(out, doc, driver)
    echo(summary_text(doc))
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
    conditions: dict[str, Any],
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
                **conditions,
                "false_verdicts": driver.intact_verdicts.get("a", 0)
                + driver.intact_verdicts.get("b", 0),
                "alarm_events": intact,
            }
        ],
        "settle_events": driver.settle_events,
        "repair_busy_retries": driver.busy_retries,
        "wall_s": round(wall_s, 1),
        "plant_s": round(driver.t_s, 1),
    }


def _extras(conditions: dict[str, Any]) -> str:
    names = {"hidden_effects": "hidden effects", "cpu_hog": "a CPU hog on every core"}
    return "".join(f", {v}" for k, v in names.items() if conditions[k])
