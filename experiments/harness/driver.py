"""The scenario driver: sends the targets, injects the rupture, waits on detector and verifier.

It is a bus client like any other (``scenario`` on the liveliness keys). It reacts to sensor
frames, so a lock-step run goes as fast as the services answer. Phases and targets come from
``ScenarioPlan``; the learning phase is stretched until the detector's anomaly model is ready (the
rupture must meet a working detector), and the rupture phase ends, at the end of a target, once the
verifier has answered. What the run shows is kept by its ``Recorder`` (``record``).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from bus import RequestError, ServiceBase, ServiceSettings, service_config
from experiments.harness.plan import EVAL_PHASES, Phase, ScenarioPlan, Target
from experiments.harness.recorder import Recorder
from schemas import keys
from schemas.messages import (
    AnomalyReport,
    Estimate,
    JointTarget,
    ModelUpdate,
    Reply,
    RuptureState,
    SensorFrame,
    SimRuptureRequest,
    SnapshotList,
    SnapshotListRequest,
    Status,
)

log = logging.getLogger("experiments.harness")

# makes the planned rupture somewhere other than the sim gateway (e.g. inside a robot emulator)
Injector = Callable[[SimRuptureRequest], Reply]

SERVICES = ("gateway", "model_store", "learner", "controller", "estimator", "detector", "verifier")


class ScenarioSettings(ServiceSettings):
    model_config = service_config("scenario")


@dataclass
class Cursor:
    phase: int = 0
    target: int = -1
    ends_at_s: float = -1.0
    extra_learn: int = 0


class ScenarioDriver(ServiceBase[ScenarioSettings]):
    name = "scenario"

    def __init__(
        self,
        settings: ScenarioSettings,
        plan: ScenarioPlan,
        inject: Injector | None = None,
        **kw: Any,
    ) -> None:
        super().__init__(settings, **kw)
        self.plan = plan
        self.inject = inject  # how the rupture is made; None: the sim gateway's sim_rupture
        self.record = Recorder(self.robot, plan, lambda: self.spec)
        self.cur = Cursor()
        self.done = threading.Event()
        self.theta_ref: np.ndarray | None = None
        self.target_seq = 0
        self.error: str | None = None
        self.max_extra_learn = 60
        # plant time between publishing a target and its taking effect: the scenario runs
        # behind the plant on a loaded machine (its frames queue up), and a target that reaches
        # the controller after its start has its motion cut short and its error taken mid-way.
        # The next target is decided and published this long before the current one ends.
        self.lead_s = 2.0
        self.ahead: tuple[int, int, float] | None = None  # (phase, target, starts at [s]) sent
        # the detector's readiness, polled off the frame path: a status request inside the frame
        # callback stalls the scenario behind the plant on a loaded machine (and a timed-out one
        # read as "not ready" stretched the learning phase)
        self.detector_ready = False
        self.detector_polls = {"ok": 0, "failed": 0}

    # --- wiring --------------------------------------------------------------------------------
    def setup(self) -> None:
        self.wait_for_spec(60.0)
        r, rec = self.robot, self.record
        self.targets = self.publisher(keys.target(r), JointTarget)
        self.subscribe_latched(keys.model(r), ModelUpdate, rec.on_model)
        self.subscribe_latched(keys.rupture(r), RuptureState, rec.on_rupture)
        self.subscribe(keys.anomaly(r), AnomalyReport, rec.on_anomaly, capacity=1024)
        self.subscribe(keys.estimate(r), Estimate, rec.on_estimate, capacity=1024)

    def start_driving(self) -> None:
        """Begin the scenario: from now on every frame moves it on."""
        self.detector_ready = self._ask_detector_ready(timeout_s=2.0)
        threading.Thread(target=self._poll_detector, name="scenario-detector", daemon=True).start()
        self.subscribe(keys.sensors(self.robot), SensorFrame, self.on_frame, capacity=1024)

    # --- one frame -----------------------------------------------------------------------------
    def on_frame(self, frame: SensorFrame) -> None:
        if self.done.is_set() or frame.theta_rad is None:
            return
        try:
            self._drive(frame)
        except Exception as exc:  # a broken scenario must end the run, not hang it
            log.exception("scenario failed")
            self.error = repr(exc)
            self.done.set()

    def _drive(self, frame: SensorFrame) -> None:
        with self.record.lock:
            phase = self.plan.phases[self.cur.phase]
            t, theta = self.record.frame(frame, phase.name, self.theta_ref)
            self._maybe_inject(t)
            if self.ahead is None and t >= self.cur.ends_at_s - self.lead_s:
                self._publish_next(t)
            if self.ahead is not None and t >= self.ahead[2]:
                self._next_target(t, theta)

    # --- the rupture ---------------------------------------------------------------------------
    def _maybe_inject(self, t: float) -> None:
        rup = self.plan.rupture
        if rup is None or self.record.injected_at_s is not None:
            return
        in_rupture_phase = self.plan.phases[self.cur.phase].name == "rupture"
        due = (rup.at_s is not None and t >= rup.at_s) or (rup.at_s is None and in_rupture_phase)
        if not due:
            return
        req = SimRuptureRequest(muscle=rup.muscle, kind=rup.kind, offset_mm=rup.offset_mm)
        # the request goes from a thread: the gateway answers it between two frames
        threading.Thread(target=self._inject, args=(req, t), daemon=True).start()
        self.record.injected_at_s = t

    def _inject(self, req: SimRuptureRequest, t: float) -> None:
        timeline = self.record.timeline
        if not self.detector_ready:
            # an explicit T_S came before the anomaly model had its samples: say so, go on
            log.warning("rupture at t=%.1f s meets a detector that is not ready yet", t)
            timeline.add(t, "detector", "not_ready_at_rupture")
        try:
            if self.inject is not None:
                reply = self.inject(req)
            else:
                reply = self.request("gateway", "sim_rupture", req, Reply, timeout_s=5.0)
            ok, err = reply.ok, reply.error
        except RequestError as exc:
            ok, err = False, str(exc)
        timeline.add(
            t,
            "scenario",
            "rupture_injected",
            muscle=req.muscle,
            kind=req.kind,
            offset_mm=req.offset_mm,
            ok=ok,
            error=err,
        )
        if not ok:
            self.error = f"rupture injection failed: {err}"

    # --- targets and phases --------------------------------------------------------------------
    def _publish_next(self, t: float) -> None:
        """Decides the target after the current one and publishes it to start when that ends."""
        phases = self.plan.phases
        index, nxt = self.cur.phase, self.cur.target + 1
        if not self._phase_goes_on(phases[index].name, t):
            index, nxt = index + 1, 0
        starts_at = max(self.cur.ends_at_s, t)
        self.ahead = (index, nxt, starts_at)
        if index >= len(phases):
            return
        phase = phases[index]
        target = _target(phase, nxt)
        self.target_seq += 1
        t0_ns = self.record.t0_ns
        assert t0_ns is not None
        # evaluation targets say so: the learner holds online learning off during them
        source = "scenario" if phase.learning else "evaluation"
        self.targets.put(
            JointTarget(
                seq=self.target_seq,
                t_ns=t0_ns + int(round(starts_at * 1e9)),
                theta_ref_rad=list(target.theta_ref_rad),
                source=source,
            )
        )

    def _next_target(self, t: float, theta: np.ndarray) -> None:
        """The current target's time is up: its error is taken, the one sent ahead begins."""
        phases, timeline = self.plan.phases, self.record.timeline
        phase = phases[self.cur.phase]
        if self.cur.target >= 0 and phase.name in EVAL_PHASES:
            assert self.theta_ref is not None
            self.record.book.target_reached(phase.name, self.theta_ref, theta)
        assert self.ahead is not None
        index, nxt, starts_at = self.ahead
        self.ahead = None
        if index >= len(phases):
            timeline.add(t, "scenario", "end")
            self.done.set()
            return
        if index != self.cur.phase:
            self.cur.phase = index
            timeline.add(t, "scenario", f"phase_{phases[index].name}")
        self.cur.target = nxt
        target = _target(phases[index], nxt)
        self.theta_ref = np.asarray(target.theta_ref_rad)
        self.cur.ends_at_s = starts_at + target.move_s + target.rest_s

    def _phase_goes_on(self, name: str, t: float) -> bool:
        phase = self.plan.phases[self.cur.phase]
        more = self.cur.target + 1 < len(phase.targets)
        if name == "learn":
            if not more and self.plan.rupture is not None and self.plan.rupture.at_s is None:
                return not self.detector_ready and self._stretch()
            return more
        if name == "rupture":
            if self.record.verdict is not None:
                return False
            injected = self.record.injected_at_s
            if injected is None:
                # a timed cut can come a little into this phase: the evaluation before it ends
                # on whole targets
                return self.plan.rupture is not None
            waited = t - injected
            if waited > self.plan.verify_timeout_s:
                self.record.timeline.add(t, "scenario", "verify_timeout", waited_s=round(waited, 2))
                return False
            return True
        return more

    def _stretch(self) -> bool:
        if self.cur.extra_learn >= self.max_extra_learn:
            return False
        self.cur.extra_learn += 1
        return True

    # --- asking the services -------------------------------------------------------------------
    def _ask_detector_ready(self, timeout_s: float) -> bool:
        try:
            st = self.request("detector", "status", None, Status, timeout_s=timeout_s)
        except RequestError:
            self.detector_polls["failed"] += 1
            return self.detector_ready  # no answer: keep what it said last
        self.detector_polls["ok"] += 1
        return bool(st.detail.get("ready"))

    def _poll_detector(self) -> None:
        while not self.done.is_set() and not self.stop_event.is_set():
            self.detector_ready = self._ask_detector_ready(timeout_s=2.0)
            self.stop_event.wait(0.25)

    def statuses(self) -> dict[str, Status | None]:
        return self.statuses_of(SERVICES)

    def statuses_of(self, names: Any) -> dict[str, Status | None]:
        out: dict[str, Status | None] = {}
        for name in names:
            try:
                out[name] = self.request(name, "status", None, Status, timeout_s=2.0)
            except RequestError:
                out[name] = None
        return out

    def snapshots(self) -> SnapshotList | None:
        try:
            return self.request(
                "model_store", "list", SnapshotListRequest(), SnapshotList, timeout_s=2.0
            )
        except RequestError:
            return None

    def wait_ready(self, timeout_s: float) -> float:
        """Until a model exists and every service answers its status; returns the wait [s]."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s and not self.stop_event.is_set():
            with self.record.lock:
                have_model = bool(self.record.model_versions)
            if have_model and all(s is not None for s in self.statuses().values()):
                return time.monotonic() - t0
            time.sleep(0.2)
        raise TimeoutError(f"the system was not ready within {timeout_s:.0f} s")


def _target(phase: Phase, index: int) -> Target:
    """The phase's ``index``-th target; a phase that goes on past its list starts it over."""
    return phase.targets[index % len(phase.targets)]
