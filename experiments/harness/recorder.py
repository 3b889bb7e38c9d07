"""The scenario's record: what the bus says during a run, kept for the summary and the plots.

The recorder is fed by the driver's callbacks (sensor frames, estimates, anomaly reports, models,
rupture states) and keeps the timeline, the errors per phase (``ErrorBook``), the detection margin,
the plotted traces and when the rupture was injected, detected and verified. It sends nothing.
Time is plant time from the first sensor frame it records.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from experiments.harness.metrics import ErrorBook, Margin, Timeline
from experiments.harness.plan import EVAL_PHASES, ScenarioPlan
from schemas.messages import AnomalyReport, Estimate, ModelUpdate, RuptureState, SensorFrame
from schemas.robot import RobotSpec

CUT_WINDOW_S = 5.0  # the unthinned anomaly trace after the rupture (anomaly_rupture.png)
THIN_S = 0.05  # the plotted traces keep one point per THIN_S of plant time (20 Hz)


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
    # every frame's tensions in the same window: the guard's signal
    cut_f_t_s: list[float] = field(default_factory=list)
    cut_f: list[list[float]] = field(default_factory=list)


class Recorder:
    """The numbers of one run; ``lock`` guards them (the driver holds it while it steps)."""

    def __init__(
        self, robot: str, plan: ScenarioPlan, spec: Callable[[], RobotSpec | None]
    ) -> None:
        self.robot, self.plan = robot, plan
        self._spec = spec  # the robot spec as the bus client knows it (None until it does)
        self.lock = threading.RLock()
        self.timeline = Timeline()
        self.book = ErrorBook()
        self.series = Series()
        self.margin = Margin()  # d_j's peaks before the rupture and until the first alarm
        self.t0_ns: int | None = None
        self.last_frame: SensorFrame | None = None
        self.injected_at_s: float | None = None
        self.detected_at_s: float | None = None
        self.first_alarm_s: float | None = None  # the first alarm after the injection
        self.flagged_now: set[int] = set()  # muscles flagged by the latest report
        self.verified_at_s: float | None = None
        self.verdict: str | None = None
        self.false_alarms = 0
        self.model_versions: list[tuple[float, int, str]] = []

    @property
    def spec(self) -> RobotSpec | None:
        return self._spec()

    def t_s(self, t_ns: int) -> float:
        return 0.0 if self.t0_ns is None else (t_ns - self.t0_ns) * 1e-9

    # --- the driver's own steps ----------------------------------------------------------------
    def frame(
        self, frame: SensorFrame, phase: str, theta_ref: np.ndarray | None
    ) -> tuple[float, np.ndarray]:
        """One sensor frame during ``phase`` (the first starts the clock); its time and θ."""
        if self.t0_ns is None:
            self.t0_ns = frame.t_ns
            self.timeline.add(0.0, "scenario", "start", seq=frame.seq)
        t = self.t_s(frame.t_ns)
        theta = np.asarray(frame.theta_rad)
        self.book.frame(frame.seq, theta, phase if phase in EVAL_PHASES else None)
        self.last_frame = frame
        s = self.series
        if not s.t_s or t - s.t_s[-1] >= THIN_S:
            s.t_s.append(t)
            s.theta.append(list(theta))
            ref = theta_ref if theta_ref is not None else theta
            s.theta_ref.append([float(x) for x in ref])
        inj = self.injected_at_s
        if inj is not None and 0.0 <= t - inj <= CUT_WINDOW_S:
            s.cut_f_t_s.append(t)
            s.cut_f.append([float(x) for x in frame.tension_n])
        return t, theta

    # --- what the services publish -------------------------------------------------------------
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
                spec = self.spec
                assert spec is not None
                mine = state.states[spec.muscle_index(rup.muscle)]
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
            if len(self.series.d_t_s) == 0 or t - self.series.d_t_s[-1] >= THIN_S:
                self.series.d_t_s.append(t)
                self.series.d.append(list(report.d))
            inj = self.injected_at_s
            if inj is not None and 0.0 <= t - inj <= CUT_WINDOW_S:
                self.series.cut_t_s.append(t)
                self.series.cut_d.append(list(report.d))
            if self.first_alarm_s is None:  # past the first alarm the pull test moves d
                self.margin.report(t, report.d, report.threshold, inj)
            # an alarm lasts while its muscle stays flagged (the guard raises a cut muscle on
            # every frame until the verdict): one event per muscle newly flagged
            new = set(report.flagged) - self.flagged_now
            self.flagged_now = set(report.flagged)
            if not new:
                return
            if self.injected_at_s is None:
                self.false_alarms += 1
                self.timeline.add(t, "detector", "false_alarm", flagged=list(report.flagged))
                return
            rup = self.plan.rupture
            if self.first_alarm_s is None:
                self.first_alarm_s = t
                self.margin.alarm(report)
            if self.detected_at_s is None and (rup is None or rup.muscle in report.flagged):
                self.detected_at_s = t
                self.margin.detected(t - self.injected_at_s)
            self.timeline.add(
                t,
                "detector",
                "anomaly",
                flagged=list(report.flagged),
                d=[round(x, 2) for x in report.d],
                raised_by={str(n): report.raised_by(n) for n in sorted(new)},
            )

    def on_estimate(self, est: Estimate) -> None:
        if self.t0_ns is None:
            return
        t = self.t_s(est.t_ns)
        self.book.estimate(est.answers_seq, t, np.asarray(est.theta_est_rad))
        with self.lock:
            if len(self.series.est_t_s) == 0 or t - self.series.est_t_s[-1] >= THIN_S:
                self.series.est_t_s.append(t)
                self.series.est.append(list(est.theta_est_rad))
