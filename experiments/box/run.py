"""``rmae experiment box``: the box task on the running system, with and without verification.

Each run starts the launcher (every service, the sim gateway, lock-step) on arm5 in a fresh state
folder, plays ``task.build_schedule`` (intact learning, the box task, #9 cut at rest, random
motion with online learning at N_thre = 2, the box task again) and stops it. ``--verify off``
runs the services without verification (``experiments.harness.run.verify_env``). Writes
``box.json`` (``runs``, ``summary``), ``report.md``, one strip of rendered key moments per arm and
``tilt.png`` (``experiments.box.report``).
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path
from typing import Any

from experiments.box.driver import BoxDriver
from experiments.box.task import build_schedule
from experiments.harness.driver import SERVICES, ScenarioSettings
from experiments.harness.run import verify_env
from schemas.messages import Status
from schemas.robots import load_robot

ROBOT = "arm5"
ARM = {True: "on", False: "off"}
N_THRE = 2  # the paper's N_online_thre in the box experiment


class BoxFailedError(RuntimeError):
    """The system did not come up, or a run did not finish in time."""


def phase_lengths(quick: bool) -> dict[str, float]:
    """Plant time of the learning phases [s]: the paper's 120 s of relearning; quick: short."""
    return {"learn_s": 15.0, "relearn_s": 30.0} if quick else {"learn_s": 60.0, "relearn_s": 120.0}


def system_env(quick: bool) -> dict[str, str]:
    env = {"RMAE_LEARNER_ONLINE_N_THRE": str(N_THRE)}
    # the initial training's epochs: 50 (half the service's default) keeps a run in minutes on
    # this machine; quick: 30 and a smaller anomaly model, as the detection matrix's quick
    env["RMAE_LEARNER_INIT_EPOCHS"] = "30" if quick else "50"
    if quick:
        env |= {"RMAE_DETECTOR_MIN_SAMPLES": "20", "RMAE_DETECTOR_N_DATA": "20"}
    return env


def run_once(
    out: Path,
    seed: int,
    verify: bool,
    quick: bool = False,
    echo: Any = print,
    phases: dict[str, float] | None = None,
) -> dict[str, Any]:
    """One run of the box experiment in ``out``; its entry of ``box.json`` (and its traces)."""
    from launcher.core import Launcher

    spec = load_robot(ROBOT)
    schedule = build_schedule(spec, seed, **(phases or phase_lengths(quick)))
    out.mkdir(parents=True, exist_ok=True)
    state = out / "state"
    if state.exists():
        shutil.rmtree(state)
    env = {**system_env(quick), **verify_env(verify)}
    t_wall = time.monotonic()
    with (out / "services.log").open("w") as log_file:
        launcher = Launcher(
            profile="sim", lockstep=True, robot=ROBOT, env=env, state_dir=state, log=log_file,
            color=False, secure=True, credentials_dir=state / "credentials",
        )  # fmt: skip
        with launcher:
            if launcher.wait_alive(list(SERVICES), robot=ROBOT, timeout_s=90.0):
                raise BoxFailedError("services not alive after 90 s")
            settings = ScenarioSettings(robot=ROBOT, **launcher.client_settings("scenario"))
            with BoxDriver(settings, schedule) as driver:
                _wait_model(driver, 600.0)
                ready_s = time.monotonic() - t_wall
                echo(f"  seed {seed} verify {ARM[verify]}: ready in {ready_s:.0f} s")
                driver.start()
                limit = time.monotonic() + 120.0 + 6.0 * schedule.t_end_s
                while not driver.done.wait(0.5):
                    launcher.check()
                    if time.monotonic() > limit:
                        raise BoxFailedError(f"the run did not finish in {limit:.0f} s")
                if driver.error is not None:
                    raise BoxFailedError(driver.error)
                learner = _status(driver, "learner")
                with driver.lock:
                    entry = _entry(driver, seed, verify, learner)
    entry["wall_s"] = round(time.monotonic() - t_wall, 1)
    entry["ready_s"] = round(ready_s, 1)
    return entry


def _entry(driver: BoxDriver, seed: int, verify: bool, learner: Status | None) -> dict[str, Any]:
    intact, after = (j.result() for j in driver.judged)
    return {
        "seed": seed,
        "verify": verify,
        "success": after["success"],
        "max_tilt_deg": after["max_tilt_deg"],
        "max_horizontal_cm": after["max_horizontal_cm"],
        "t_drop_s": after["t_drop_s"],
        "waypoint_errors": after["waypoint_errors"],
        "after_cut": after,
        "intact": intact,
        "t_cut_s": driver.schedule.t_cut_s,
        "plant_s": round(driver.t_s, 2),
        "rupture_states": [e for e in driver.events if e["event"] == "rupture_state"],
        "events": driver.events,
        "learner": None if learner is None else _learner_counts(learner),
        "traces": {
            "tilt": {j.window.name: j.trace for j in driver.judged},
            "joint_error": driver.joint_errors,
            "cut_muscle": driver.cut_muscle,
            "theta": driver.theta_trace,
        },
    }


def _learner_counts(st: Status) -> dict[str, Any]:
    keep = ("verify", "n_samples", "samples", "updates", "pauses", "resets", "samples_gated",
            "samples_dropped", "reports_unacted", "rupture_aware")  # fmt: skip
    return {k: st.detail.get(k) for k in keep} | {"model_version": st.model_version}


def _status(driver: BoxDriver, name: str) -> Status | None:
    try:
        st: Status = driver.request(name, "status", None, Status, timeout_s=3.0)
        return st
    except Exception:
        return None


def _wait_model(driver: BoxDriver, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        st = _status(driver, "learner")
        if st is not None and st.model_version is not None:
            return
        time.sleep(0.5)
    raise BoxFailedError(f"no model within {timeout_s:.0f} s")


def run_box(
    out: Path,
    seeds: int = 5,
    verify: tuple[bool, ...] = (True, False),
    quick: bool = False,
    echo: Any = print,
    render: bool = True,
    work: Path | None = None,
) -> dict[str, Any]:
    """Every seed with each ``verify`` arm; writes DIR's outputs and returns box.json. Each run's
    state folder and service log go to ``work`` (default: a new temporary folder)."""
    import tempfile

    from experiments.box.report import build_doc, write_outputs

    work = work or Path(tempfile.mkdtemp(prefix="rmae-box-"))
    echo(f"box task: {seeds} seed(s) × verify {[ARM[v] for v in verify]}; run folders in {work}")
    t0 = time.monotonic()
    runs = []
    for seed in range(seeds):
        for v in verify:
            runs.append(run_once(work / f"seed{seed}_{ARM[v]}", seed, v, quick, echo))
            r = runs[-1]
            echo(
                f"  seed {seed} verify {ARM[v]}: intact "
                f"{'ok' if r['intact']['success'] else 'DROPPED'}, after the cut "
                f"{'ok' if r['success'] else 'DROPPED'} (tilt {r['max_tilt_deg']:.1f}°, "
                f"horizontal {r['max_horizontal_cm']:.1f} cm) in {r['wall_s']:.0f} s"
            )
            # every run's outputs at once: a long experiment stopped early keeps what it ran
            doc = build_doc(runs, quick, time.monotonic() - t0, phase_lengths(quick))
            write_outputs(out, doc, runs, render=render and len(runs) == seeds * len(verify))
    return doc
