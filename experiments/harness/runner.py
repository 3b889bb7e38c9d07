"""The scenario runner: drives targets, injects the rupture, watches the bus, collects the numbers.

It is a bus client like any other (``scenario`` on the liveliness keys). Time is plant time from
the first sensor frame after the system is ready; it reacts to frames, so a lock-step run goes
as fast as the services answer. Phases and targets come from ``ScenarioPlan``; the learning phase
is stretched until the detector's anomaly model is ready (the rupture must meet a working
detector), and the rupture phase ends, at the end of a target, once the verifier has answered.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bus import RequestError, ServiceBase, ServiceSettings, service_config
from bus.model_codec import wait_spec
from experiments.harness.metrics import ErrorBook, Margin, Timeline
from experiments.harness.plan import EVAL_PHASES, ScenarioPlan, Target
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
    SnapshotRequest,
    Status,
)

log = logging.getLogger("experiments.harness")

# makes the planned rupture somewhere other than the sim gateway (e.g. inside a robot emulator)
Injector = Callable[[SimRuptureRequest], Reply]

CUT_WINDOW_S = 5.0  # the unthinned anomaly trace after the rupture (anomaly_rupture.png)

SERVICES = ("gateway", "model_store", "learner", "controller", "estimator", "detector", "verifier")


class ScenarioSettings(ServiceSettings):
    model_config = service_config("scenario")


@dataclass
class Cursor:
    phase: int = 0
    target: int = -1
    ends_at_s: float = -1.0
    extra_learn: int = 0


@dataclass
class Series:
    """Downsampled traces for the report's plots."""

    t_s: list[float] = field(default_factory=list)
    theta: list[list[float]] = field(default_factory=list)
    theta_ref: list[list[float]] = field(default_factory=list)
    d_t_s: list[float] = field(default_factory=list)
    d: list[list[float]] = field(default_factory=list)
    est_t_s: list[float] = field(default_factory=list)
    est: list[list[float]] = field(default_factory=list)
    # every anomaly report in the CUT_WINDOW_S after the rupture, unthinned
    cut_t_s: list[float] = field(default_factory=list)
    cut_d: list[list[float]] = field(default_factory=list)


class ScenarioRunner(ServiceBase):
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
        self.timeline = Timeline()
        self.book = ErrorBook()
        self.series = Series()
        self.margin = Margin()  # d_j's peaks before the rupture and until the first alarm
        self.cur = Cursor()
        self.t0_ns: int | None = None
        self.done = threading.Event()
        self.lock = threading.RLock()
        self.theta_ref: np.ndarray | None = None
        self.last_frame: SensorFrame | None = None
        self.target_seq = 0
        self.injected_at_s: float | None = None
        self.detected_at_s: float | None = None
        self.first_alarm_s: float | None = None  # the first alarm after the injection
        self.verified_at_s: float | None = None
        self.verdict: str | None = None
        self.false_alarms = 0
        self.model_versions: list[tuple[float, int, str]] = []
        self.error: str | None = None
        self.max_extra_learn = 60
        # plant time between publishing a target and its taking effect: the scenario runs
        # behind the plant on a loaded machine (its frames queue up), and a target that reached
        # the controller after its start had its motion cut short and the error taken mid-way
        # (0.27 and 0.67 rad on the last two targets of one run, 0.5 s ahead). The next target
        # is decided and published this long before the current one ends.
        self.lead_s = 2.0
        self.ahead: tuple[int, int, float] | None = None  # (phase, target, starts at [s]) sent
        # the detector's readiness, polled off the frame path: a status request inside the frame
        # callback stalls the scenario behind the plant on a loaded machine (and a timed-out one
        # read as "not ready" stretched the learning phase)
        self.detector_ready = False
        self.detector_polls = {"ok": 0, "failed": 0}

    # --- wiring --------------------------------------------------------------------------------
    def setup(self) -> None:
        wait_spec(self, 60.0)
        r = self.robot
        self.targets = self.publisher(keys.target(r), JointTarget)
        self.subscribe_latched(keys.model(r), ModelUpdate, self.on_model)
        self.subscribe_latched(keys.rupture(r), RuptureState, self.on_rupture)
        self.subscribe(keys.anomaly(r), AnomalyReport, self.on_anomaly, capacity=1024)
        self.subscribe(keys.estimate(r), Estimate, self.on_estimate, capacity=1024)

    def start_driving(self) -> None:
        """Begin the scenario: from now on every frame moves it on."""
        self.detector_ready = self._ask_detector_ready(timeout_s=2.0)
        threading.Thread(target=self._poll_detector, name="scenario-detector", daemon=True).start()
        self.subscribe(keys.sensors(self.robot), SensorFrame, self.on_frame, capacity=1024)

    def t_s(self, t_ns: int) -> float:
        return 0.0 if self.t0_ns is None else (t_ns - self.t0_ns) * 1e-9

    # --- observers -----------------------------------------------------------------------------
    def on_model(self, update: ModelUpdate) -> None:
        t = self.t_s(update.t_ns) if self.t0_ns is not None else 0.0
        with self.lock:
            self.model_versions.append((t, update.version, update.origin))
        if update.origin != "online" or update.version == 1:
            self.timeline.add(
                t, "learner", f"model_{update.origin}", version=update.version, r=list(update.r)
            )

    def on_rupture(self, state: RuptureState) -> None:
        with self.lock:
            if state.version == 0:
                return
            t = self.t_s(state.t_ns)
            self.timeline.add(
                t,
                "verifier",
                "rupture_state",
                version=state.version,
                states=list(state.states),
                r=list(state.r),
                offsets_mm=list(state.offsets_mm),
                reason=state.reason,
            )
            rup = self.plan.rupture
            if rup is not None and self.injected_at_s is not None and self.verdict is None:
                # the verdict on the injected muscle: a state published for another flagged
                # muscle (that muscle still "intact") is not one
                mine = state.states[self.spec_or_raise().muscle_index(rup.muscle)]
                if mine != "intact":
                    self.verdict = mine
                    self.verified_at_s = t
                    if self.detected_at_s is None:
                        # the alarm named a working synergist first and the verifier moved on to
                        # the injected muscle: the rupture was detected by that first alarm
                        self.detected_at_s = self.first_alarm_s
                        if self.first_alarm_s is not None:
                            self.margin.detected(self.first_alarm_s - self.injected_at_s)

    def on_anomaly(self, report: AnomalyReport) -> None:
        if self.t0_ns is None:
            return
        t = self.t_s(report.t_ns)
        with self.lock:
            if len(self.series.d_t_s) == 0 or t - self.series.d_t_s[-1] >= 0.05:
                self.series.d_t_s.append(t)
                self.series.d.append(list(report.d))
            inj = self.injected_at_s
            if inj is not None and 0.0 <= t - inj <= CUT_WINDOW_S:
                self.series.cut_t_s.append(t)
                self.series.cut_d.append(list(report.d))
            if self.first_alarm_s is None:  # past the first alarm the pull test moves d
                self.margin.report(t, report.d, report.threshold, inj)
            if not report.flagged:
                return
            if self.injected_at_s is None:
                self.false_alarms += 1
                self.timeline.add(t, "detector", "false_alarm", flagged=list(report.flagged))
                return
            rup = self.plan.rupture
            if self.first_alarm_s is None:
                self.first_alarm_s = t
                self.margin.alarm(report.d)
            if self.detected_at_s is None and (rup is None or rup.muscle in report.flagged):
                self.detected_at_s = t
                self.margin.detected(t - self.injected_at_s)
            self.timeline.add(
                t,
                "detector",
                "anomaly",
                flagged=list(report.flagged),
                d=[round(x, 2) for x in report.d],
            )

    def on_estimate(self, est: Estimate) -> None:
        if self.t0_ns is None:
            return
        t = self.t_s(est.t_ns)
        self.book.estimate(est.answers_seq, t, np.asarray(est.theta_est_rad))
        with self.lock:
            if len(self.series.est_t_s) == 0 or t - self.series.est_t_s[-1] >= 0.05:
                self.series.est_t_s.append(t)
                self.series.est.append(list(est.theta_est_rad))

    def spec_or_raise(self) -> Any:
        assert self.spec is not None
        return self.spec

    # --- the driver ----------------------------------------------------------------------------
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
        with self.lock:
            if self.t0_ns is None:
                self.t0_ns = frame.t_ns
                self.timeline.add(0.0, "scenario", "start", seq=frame.seq)
            t = self.t_s(frame.t_ns)
            theta = np.asarray(frame.theta_rad)
            phase = self.plan.phases[self.cur.phase]
            self.book.frame(frame.seq, theta, phase.name if phase.name in EVAL_PHASES else None)
            self.last_frame = frame
            if not self.series.t_s or t - self.series.t_s[-1] >= 0.05:
                self.series.t_s.append(t)
                self.series.theta.append(list(theta))
                ref = self.theta_ref if self.theta_ref is not None else theta
                self.series.theta_ref.append([float(x) for x in ref])
            self._maybe_inject(t)
            if self.ahead is None and t >= self.cur.ends_at_s - self.lead_s:
                self._publish_next(t)
            if self.ahead is not None and t >= self.ahead[2]:
                self._next_target(t, theta)

    def _maybe_inject(self, t: float) -> None:
        rup = self.plan.rupture
        if rup is None or self.injected_at_s is not None:
            return
        in_rupture_phase = self.plan.phases[self.cur.phase].name == "rupture"
        due = (rup.at_s is not None and t >= rup.at_s) or (rup.at_s is None and in_rupture_phase)
        if not due:
            return
        req = SimRuptureRequest(muscle=rup.muscle, kind=rup.kind, offset_mm=rup.offset_mm)
        # the request goes from a thread: the gateway answers it between two frames
        threading.Thread(target=self._inject, args=(req, t), daemon=True).start()
        self.injected_at_s = t

    def _inject(self, req: SimRuptureRequest, t: float) -> None:
        if self._detector_not_ready():
            # an explicit T_S came before the anomaly model had its samples: say so, go on
            log.warning("rupture at t=%.1f s meets a detector that is not ready yet", t)
            self.timeline.add(t, "detector", "not_ready_at_rupture")
        try:
            if self.inject is not None:
                reply = self.inject(req)
            else:
                reply = self.request("gateway", "sim_rupture", req, Reply, timeout_s=5.0)
            ok, err = reply.ok, reply.error
        except RequestError as exc:
            ok, err = False, str(exc)
        self.timeline.add(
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
        target = self._target(phase, nxt)
        self.target_seq += 1
        assert self.t0_ns is not None
        # evaluation targets say so: the learner holds online learning off during them
        source = "scenario" if phase.learning else "evaluation"
        self.targets.put(
            JointTarget(
                seq=self.target_seq,
                t_ns=self.t0_ns + int(round(starts_at * 1e9)),
                theta_ref_rad=list(target.theta_ref_rad),
                source=source,
            )
        )

    def _next_target(self, t: float, theta: np.ndarray) -> None:
        """The current target's time is up: its error is taken, the one sent ahead begins."""
        phases = self.plan.phases
        phase = phases[self.cur.phase]
        if self.cur.target >= 0 and phase.name in EVAL_PHASES:
            assert self.theta_ref is not None
            self.book.target_reached(phase.name, self.theta_ref, theta)
        assert self.ahead is not None
        index, nxt, starts_at = self.ahead
        self.ahead = None
        if index >= len(phases):
            self.timeline.add(t, "scenario", "end")
            self.done.set()
            return
        if index != self.cur.phase:
            self.cur.phase = index
            self.timeline.add(t, "scenario", f"phase_{phases[index].name}")
        self.cur.target = nxt
        target = self._target(phases[index], nxt)
        self.theta_ref = np.asarray(target.theta_ref_rad)
        self.cur.ends_at_s = starts_at + target.move_s + target.rest_s

    def _target(self, phase: Any, index: int) -> Target:
        if index < len(phase.targets):
            return phase.targets[index]  # type: ignore[no-any-return]
        return phase.targets[index % len(phase.targets)]  # type: ignore[no-any-return]

    def _phase_goes_on(self, name: str, t: float) -> bool:
        phase = self.plan.phases[self.cur.phase]
        more = self.cur.target + 1 < len(phase.targets)
        if name == "learn":
            if not more and self.plan.rupture is not None and self.plan.rupture.at_s is None:
                return self._detector_not_ready() and self._stretch()
            return more
        if name == "rupture":
            if self.verdict is not None:
                return False
            assert self.injected_at_s is not None or self.plan.rupture is None
            waited = t - (self.injected_at_s or t)
            if waited > self.plan.verify_timeout_s:
                self.timeline.add(t, "scenario", "verify_timeout", waited_s=round(waited, 2))
                return False
            return True
        return more

    def _stretch(self) -> bool:
        if self.cur.extra_learn >= self.max_extra_learn:
            return False
        self.cur.extra_learn += 1
        return True

    def _detector_not_ready(self) -> bool:
        return not self.detector_ready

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

    # --- after the run -------------------------------------------------------------------------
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
                "model_store", "list", SnapshotRequest(reason="list"), SnapshotList, timeout_s=2.0
            )
        except RequestError:
            return None

    def wait_ready(self, timeout_s: float) -> float:
        """Until a model exists and every service answers its status; returns the wait [s]."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s and not self.stop_event.is_set():
            with self.lock:
                have_model = bool(self.model_versions)
            if have_model and all(s is not None for s in self.statuses().values()):
                return time.monotonic() - t0
            time.sleep(0.2)
        raise TimeoutError(f"the system was not ready within {timeout_s:.0f} s")
