"""A short live run on a loopback bus, recorded: gateway (MuJoCo twin, lock-step), learner,
estimator and detector services, a posture driver in the controller's place, and a rupture.

Everything runs in this process as the services' own classes, each on its own zenoh session, so
the bus traffic is real. The driver holds random postures (the twin's wrapped-route statics, as
``rmae sim run`` commands them) so the detector collects its rest samples, then asks the gateway
for a rupture; there is no verifier, so the detector resumes after ``verify_timeout_s`` and
flags again, which gives several detections to compare.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from bus import ServiceBase, ServiceSettings, build_config, service_config
from bus.tap import BusTap
from schemas import keys
from schemas.messages import AnomalyReport, LengthCommand, Reply, SensorFrame, SimRuptureRequest
from schemas.recording import BusRecorder
from schemas.robot import RobotSpec

HOLD_S, RAMP_S = 1.0, 0.3


class DriverSettings(ServiceSettings):
    model_config = service_config("driver")


@dataclass
class Plan:
    rupture_after_ready_s: float = 1.0
    run_after_rupture_s: float = 3.5
    muscle: int = 2
    postures: int = 12
    max_s: float = 30.0
    inject: bool = True  # False on a replay: the log already holds its rupture
    end_t_ns: int | None = None  # stop at this plant time (a replay: its last frame)


class PostureDriver(ServiceBase):
    """Answers every frame with a length command (as the controller would) and injects a rupture."""

    name = "driver"

    def __init__(self, settings: ServiceSettings, spec: RobotSpec, plan: Plan) -> None:
        super().__init__(settings)
        from sim_plant.runner import random_targets
        from sim_plant.statics import StaticsCommander

        commander = StaticsCommander(spec)
        targets = random_targets(spec, plan.postures, np.random.default_rng(7), commander)
        self.commands = [commander.command_mm(t)[0] for t in targets]
        self.plan, self.period_s = plan, spec.control.period_s
        self.t0_ns: int | None = None
        self.l_prev: np.ndarray | None = None
        self.l_start: np.ndarray | None = None
        self.injected: dict[str, Any] = {}
        self.ready_at_s: float | None = None
        self.t_s = 0.0
        self.done = threading.Event()
        self.seq = 0

    def setup(self) -> None:
        self.out = self.publisher(keys.command(self.robot), LengthCommand)
        self.subscribe(keys.sensors(self.robot), SensorFrame, self.on_frame, capacity=4)
        self.subscribe(keys.anomaly(self.robot), AnomalyReport, self.on_anomaly, capacity=64)

    def on_anomaly(self, report: AnomalyReport) -> None:
        if self.ready_at_s is None and any(x > 0 for x in report.d):
            self.ready_at_s = self.t_s

    def on_frame(self, frame: SensorFrame) -> None:
        if self.t0_ns is None:
            self.t0_ns = frame.t_ns
        t = self.t_s = (frame.t_ns - self.t0_ns) * 1e-9
        p = self.plan
        due = self.ready_at_s is not None and t >= self.ready_at_s + p.rupture_after_ready_s
        if due and p.inject and not self.injected:
            self.injected = {"t_s": t, "t_ns": frame.t_ns}
            threading.Thread(target=self._rupture, daemon=True).start()
        if t >= p.max_s or (self.injected and t >= self.injected["t_s"] + p.run_after_rupture_s):
            self.done.set()
        if p.end_t_ns is not None and frame.t_ns >= p.end_t_ns:
            self.done.set()
        j, into = divmod(t, HOLD_S)
        goal = self.commands[int(j) % len(self.commands)]
        if self.l_start is None or into < self.period_s / 2:
            self.l_start = np.asarray(frame.length_mm) if self.l_prev is None else self.l_prev
        w = min(1.0, (into + self.period_s) / RAMP_S)
        self.l_prev = self.l_start + w * (goal - self.l_start)
        self.seq += 1
        self.out.put(
            LengthCommand(seq=self.seq, answers_seq=frame.seq, t_ns=frame.t_ns,
                          l_ref_mm=[float(x) for x in self.l_prev], source="controller")
        )  # fmt: skip

    def _rupture(self) -> None:
        req = SimRuptureRequest(muscle=self.plan.muscle, kind="a", offset_mm=0.0)
        reply = self.request("gateway", "sim_rupture", req, Reply, timeout_s=5.0)
        self.injected["ok"] = reply.ok


@dataclass
class LiveRun:
    recording: Path
    injected: dict[str, Any]
    statuses: dict[str, Any] = field(default_factory=dict)


def _start(svc: ServiceBase) -> threading.Thread:
    thread = threading.Thread(target=svc.run, name=svc.name, daemon=True)
    thread.start()
    return thread


def run_live(
    out: Path,
    endpoint: str,
    spec: RobotSpec,
    plan: Plan | None = None,
    backend: dict[str, Any] | None = None,
    timeout_s: float = 40.0,
) -> LiveRun:
    """Run the system on ``endpoint`` and record everything under ``rmae/**`` into ``out``."""
    from hw_gateway.service import GatewayService
    from hw_gateway.settings import GatewaySettings
    from services.detector.service import DetectorService, DetectorSettings
    from services.estimator.service import EstimatorService, EstimatorSettings
    from services.learner.service import LearnerService, LearnerSettings

    plan = plan or Plan()
    common: dict[str, Any] = {"robot": spec.name, "zenoh_connect": [endpoint], "lockstep": True}
    services: list[ServiceBase] = [
        LearnerService(LearnerSettings(**common, init_epochs=4, init_samples=2000,
                                       store_wait_s=0.0, online_n_thre=4)),
        DetectorService(DetectorSettings(**common, min_samples=5, n_data=5, verify_timeout_s=1.0)),
        EstimatorService(EstimatorSettings(**common, method="plain")),
    ]  # fmt: skip
    gateway = GatewayService(GatewaySettings(**common, backend=backend or {"kind": "sim"},
                                             step_timeout_s=0.2))  # fmt: skip
    driver = PostureDriver(DriverSettings(**common), spec, plan)
    with zenoh.open(build_config(connect=[endpoint])) as session, BusRecorder(out) as rec:
        tap = BusTap(session, rec, ["rmae/**"])
        threads = [_start(s) for s in services]
        _wait(lambda: all(s.session is not None for s in services), 20.0)
        threads.append(_start(gateway))
        _wait(lambda: _model_published(services[0]), 30.0)  # frames then meet a model at once
        threads.append(_start(driver))
        ok = driver.done.wait(timeout_s)
        statuses = {s.name: s.status().model_dump() for s in (*services, gateway)}
        for s in (driver, gateway, *services):
            s.stop()
        for t in threads:
            t.join(5.0)
        tap.close()
    if not ok or (plan.inject and not driver.injected):
        raise TimeoutError(f"the live run did not finish in {timeout_s} s: {driver.injected}")
    return LiveRun(out, dict(driver.injected), statuses)


def _model_published(learner: ServiceBase[Any]) -> bool:
    return learner.versions()[0] is not None  # the model version its status reports


def _wait(pred: Any, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > end:
            raise TimeoutError("the system did not come up")
        time.sleep(0.02)
