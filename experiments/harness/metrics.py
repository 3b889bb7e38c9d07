"""The run's numbers: control and estimation errors per evaluation phase, and the timeline.

RMSE_control is ‖θ_ref − θ_cur‖₂ at the end of each target's rest, averaged over the targets;
RMSE_est is ‖θ_est − θ_cur‖₂ averaged over every frame of the phase (estimates are matched to
the sensor frame they answer, so a slow estimator is judged on the frame it saw). The detection
margin is each muscle's highest d_j before the rupture and from it until the first alarm after
it, from every anomaly report (the plotted series is thinned; a peak must not be).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from schemas.messages import AnomalyReport


@dataclass
class Event:
    t_s: float
    service: str
    event: str
    detail: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            "t_s": round(self.t_s, 4),
            "service": self.service,
            "event": self.event,
            "detail": self.detail,
        }


@dataclass
class Timeline:
    events: list[Event] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, t_s: float, service: str, event: str, **detail: Any) -> Event:
        ev = Event(t_s, service, event, detail)
        with self.lock:
            self.events.append(ev)
        return ev

    def first(self, event: str, service: str | None = None) -> Event | None:
        with self.lock:
            for ev in self.events:
                if ev.event == event and (service is None or ev.service == service):
                    return ev
        return None

    def sorted(self) -> list[Event]:
        with self.lock:
            return sorted(self.events, key=lambda e: e.t_s)


@dataclass
class ErrorBook:
    """Errors per phase, fed from the scenario's callbacks."""

    theta_by_seq: OrderedDict[int, np.ndarray] = field(default_factory=OrderedDict)
    phase_by_seq: dict[int, str] = field(default_factory=dict)
    control: dict[str, list[float]] = field(default_factory=dict)
    est: dict[str, list[float]] = field(default_factory=dict)
    est_series: list[tuple[float, float, float]] = field(default_factory=list)  # t, est, true
    lock: threading.Lock = field(default_factory=threading.Lock)
    keep: int = 2000

    def frame(self, seq: int, theta_rad: np.ndarray, phase: str | None) -> None:
        with self.lock:
            self.theta_by_seq[seq] = theta_rad
            if phase is not None:
                self.phase_by_seq[seq] = phase
            while len(self.theta_by_seq) > self.keep:
                old, _ = self.theta_by_seq.popitem(last=False)
                self.phase_by_seq.pop(old, None)

    def estimate(self, answers_seq: int, t_s: float, theta_est_rad: np.ndarray) -> None:
        with self.lock:
            true = self.theta_by_seq.get(answers_seq)
            if true is None:
                return
            err = float(np.linalg.norm(theta_est_rad - true))
            self.est_series.append((t_s, float(theta_est_rad[0]), float(true[0])))
            phase = self.phase_by_seq.get(answers_seq)
            if phase is not None:
                self.est.setdefault(phase, []).append(err)

    def target_reached(self, phase: str, theta_ref: np.ndarray, theta_cur: np.ndarray) -> float:
        err = float(np.linalg.norm(theta_ref - theta_cur))
        with self.lock:
            self.control.setdefault(phase, []).append(err)
        return err

    def per_target(self, phases: tuple[str, ...]) -> dict[str, list[float]]:
        """Each evaluation target's control error, in the order driven (which target dominates)."""
        with self.lock:
            return {p: [round(e, 5) for e in self.control.get(p, [])] for p in phases}

    def rmse(self, which: str, phases: tuple[str, ...]) -> dict[str, float | None]:
        book = self.control if which == "control" else self.est
        with self.lock:
            return {p: (float(np.mean(book[p])) if book.get(p) else None) for p in phases}


@dataclass
class Margin:
    """Per muscle, the highest d_j before the rupture and from it until the first alarm."""

    before: list[float] = field(default_factory=list)
    after: list[float] = field(default_factory=list)
    at_alarm: list[float] | None = None  # d at the first flag after the rupture
    raised_by: dict[int, str] = field(default_factory=dict)  # that flag's muscles: model/guard
    threshold: float | None = None
    detected_after_s: float | None = None  # from the cut to the cut muscle's alarm

    def report(
        self, t_s: float, d: list[float], threshold: float, injected_at_s: float | None
    ) -> None:
        """One anomaly report at plant time ``t_s``; ``injected_at_s`` None: before the cut.
        The caller stops reporting after the first alarm (a pull test moves d after it)."""
        self.threshold = threshold
        if injected_at_s is None:
            self.before = _top(self.before, d)
        elif t_s >= injected_at_s:
            self.after = _top(self.after, d)

    def alarm(self, report: AnomalyReport) -> None:
        if self.at_alarm is None:
            self.at_alarm = list(report.d)
            self.raised_by = {n: report.raised_by(n) for n in report.flagged}

    def detected(self, after_s: float) -> None:
        if self.detected_after_s is None:
            self.detected_after_s = after_s

    def as_dict(self) -> dict[str, Any]:
        return {
            "threshold": self.threshold,
            "d_peak_before_rupture": _rounded(self.before),
            "d_peak_after_rupture": _rounded(self.after),
            "d_at_first_alarm": _rounded(self.at_alarm or []),
            "first_alarm_raised_by": {str(n): by for n, by in self.raised_by.items()},
            "detected_after_s": None
            if self.detected_after_s is None
            else round(self.detected_after_s, 3),
        }


def _rounded(d: list[float]) -> list[float] | None:
    return [round(x, 2) for x in d] or None


def _top(peak: list[float], d: list[float]) -> list[float]:
    return list(d) if not peak else [max(p, x) for p, x in zip(peak, d, strict=True)]
