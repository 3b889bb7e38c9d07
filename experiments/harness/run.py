"""Running a scenario against a live bus, and the demo: the whole system through the launcher.

``run_scenario`` needs a running system (``rmae up`` or compose); ``run_demo`` starts one with the
launcher in a fresh state folder under DIR, runs the scenario, writes DIR's outputs and stops it.
``verify_env(False)`` is the environment of the system without verification (the verifier sends
no r, the learner acts on no alarm), as the paper's run without it.
"""

from __future__ import annotations

import logging
import shutil
import time
from pathlib import Path
from typing import Any

from experiments.harness.driver import SERVICES, Injector, ScenarioDriver, ScenarioSettings
from experiments.harness.plan import RuptureSpec, ScenarioPlan, build_plan
from experiments.harness.report import metrics_text, timeline_text, write_outputs
from experiments.harness.summary import build_summary
from schemas.robots import load_robot

log = logging.getLogger("experiments.harness")


class ScenarioFailedError(RuntimeError):
    """The scenario could not finish (system not ready, timeout, a service died)."""


def verify_env(verify: bool) -> dict[str, str]:
    """The services' settings for ``--verify on|off`` (on: the system as built, nothing set)."""
    if verify:
        return {}
    return {"RMAE_VERIFIER_VERIFY": "off", "RMAE_LEARNER_VERIFY": "off"}


def run_scenario(
    settings: ScenarioSettings,
    plan: ScenarioPlan,
    out: Path | None = None,
    ready_timeout_s: float = 180.0,
    run_timeout_s: float = 900.0,
    alive_check: Any = None,
    echo: Any = print,
    inject: Injector | None = None,
) -> dict[str, Any]:
    """Drive ``plan`` on the bus of ``settings``; returns the summary (and writes ``out``)."""
    wall0 = time.monotonic()
    with ScenarioDriver(settings, plan, inject=inject) as driver:
        rec = driver.record
        waited = driver.wait_ready(ready_timeout_s)
        echo(f"system ready after {waited:.1f} s (model v{rec.model_versions[-1][1]})")
        driver.start_driving()
        t_run = time.monotonic()
        watch = _AnswerWatch(driver)
        while not driver.done.wait(0.5):
            if alive_check is not None:
                alive_check()
            watch.check()
            if time.monotonic() - t_run > run_timeout_s:
                raise ScenarioFailedError(f"the scenario did not finish in {run_timeout_s:.0f} s")
        if driver.error is not None:
            raise ScenarioFailedError(driver.error)
        wall = time.monotonic() - t_run
        plant_s = rec.t_s(rec.last_frame.t_ns) if rec.last_frame is not None else 0.0
        time.sleep(0.3)  # let the last rupture state settle in every status
        statuses = driver.statuses()
        summary = build_summary(rec, statuses, driver.snapshots())
        extra = {
            "wall_s_total": round(time.monotonic() - wall0, 2),
            "wall_s_scenario": round(wall, 2),
            "plant_s": round(plant_s, 2),
            "real_time_factor": round(plant_s / wall, 2) if wall > 0 else None,
            "statuses": {
                k: (v.model_dump() if v is not None else None) for k, v in statuses.items()
            },
            "model_versions_published": len(rec.model_versions),
        }
    # the driver is closed: no handler appends to its record's traces while they are plotted
    echo(timeline_text(summary))
    echo(metrics_text(summary))
    echo(f"plant {plant_s:.1f} s in {wall:.1f} s wall ({extra['real_time_factor']}x)")
    if out is not None:
        write_outputs(out, summary, rec.series, extra)
        echo(f"wrote {out / 'summary.json'} and {out / 'report.md'}")
    summary["_run"] = {k: extra[k] for k in ("wall_s_total", "plant_s", "real_time_factor")}
    return summary


class _AnswerWatch:
    """Fails the run when frames go on but no command answers them (a controller that errs)."""

    def __init__(self, driver: ScenarioDriver, every_s: float = 5.0, limit_s: float = 20.0):
        self.driver, self.every_s, self.limit_s = driver, every_s, limit_s
        self.last_poll = time.monotonic()
        self.last_answer: tuple[int, float] | None = None

    def check(self) -> None:
        now = time.monotonic()
        if now - self.last_poll < self.every_s:
            return
        self.last_poll = now
        st = self.driver.statuses_of(["gateway"]).get("gateway")
        if st is None:
            return
        answered = int(st.detail.get("answered_seq", -1))
        if self.last_answer is None or answered != self.last_answer[0]:
            self.last_answer = (answered, now)
        elif now - self.last_answer[1] > self.limit_s:
            ctl = self.driver.statuses_of(["controller"]).get("controller")
            errors = None if ctl is None else ctl.detail.get("errors")
            raise ScenarioFailedError(
                f"no command has answered a frame for {self.limit_s:.0f} s "
                f"(controller errors: {errors}); see the service logs"
            )


def run_demo(
    robot: str,
    rupture: str | None,
    lockstep: bool,
    out: Path,
    seed: int = 0,
    env: dict[str, str] | None = None,
    plan_kw: dict[str, Any] | None = None,
    echo: Any = print,
    profile: str = "sim",
    inject: Injector | None = None,
    verify: bool = True,
) -> dict[str, Any]:
    """The whole system through the launcher on ``robot`` with ``rupture`` (``MUSCLE:a|b@T_S``);
    ``verify`` False runs it without verification."""
    from launcher.core import Launcher

    spec = load_robot(robot)
    rup = RuptureSpec.parse(rupture, spec) if rupture else None
    plan = build_plan(spec, rup, seed=seed, **(plan_kw or {}))
    out.mkdir(parents=True, exist_ok=True)
    state = out / "state"
    # a demo tells the whole story from an untrained robot: no model or rupture state carried
    # over from an earlier run in the same folder
    if state.exists():
        shutil.rmtree(state)
    with (out / "services.log").open("w") as log_file:
        launcher = Launcher(
            profile=profile,
            lockstep=lockstep,
            robot=robot,
            env={**(env or {}), **verify_env(verify)},
            state_dir=state,
            log=log_file,
            color=False,
            # the bus with identities, as `rmae up` runs it: each service may put only its own
            # keys, and the scenario has its own (targets, the simulator's controls)
            secure=True,
            credentials_dir=state / "credentials",
        )
        echo(
            f"starting the system on {robot} ({'lock-step' if lockstep else 'real time'}); "
            f"service logs in {out / 'services.log'}"
        )
        with launcher:
            missing = launcher.wait_alive(list(SERVICES), robot=robot, timeout_s=60.0)
            if missing:
                raise ScenarioFailedError(f"services not alive after 60 s: {sorted(missing)}")
            settings = ScenarioSettings(robot=robot, **launcher.client_settings("scenario"))
            summary = run_scenario(
                settings, plan, out, alive_check=launcher.check, echo=echo, inject=inject
            )
    (out / "summary.json").touch()
    return summary
