"""The detector's core: the anomaly model from online-learning samples, d_j per sensor frame,
and the model-free guard beside it.

Samples are chosen by the online learner's own rule (stationary, far enough from the previous
sample), run here on the same frames, so detector and learner see the same samples without a
side channel. On a flag the model stops updating until a new rupture state arrives (or, so a lost
verdict cannot blind it forever, ``verify_timeout_s`` of plant time passes). A new (a) or (b),
or a muscle repaired, drops every sample; the model is rebuilt from new ones.

The guard (robot.guard) watches every muscle's tension from the first frame, before there is a
model or while the anomaly model still collects its samples, and after that as a second opinion:
its alarms join ``flagged`` and go to the same verifier. A frame in which a muscle reads as
suspect (by the guard, or an alarm of either) never enters the window, and the report says so,
so the learner keeps it out of its store too. A muscle the verifier found working (c) is muted in
the guard until its tension has recovered.

A quiet frame (nothing flagged or suspect, every intact d_j under the gate, the model's readiness
unchanged) needs no report of its own: with ``report_every`` = k only every k-th quiet frame is
reported, each vouching for the quiet frames before it (the learner stores a waiting sample once a
later clean report arrives). Every other frame is reported at once. The default 1 reports all.

The window survives restarts: every new sample answers a ``DetectorState`` (published latched,
kept by the model-store), and ``adopt`` loads a stored one when it describes the same robot (the
same rupture-state version).
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from bus.core import ServiceCore
from rmae.detector import AnomalyDetector, over_gate
from rmae.model import RmaeModel
from rmae.online import OnlineLearner
from rmae.params import DetectParams, OnlineParams
from robot.guard import RuptureGuard
from robot.rupture import new_breaks, repairs, robot_changed
from schemas._base import BusMessage
from schemas.messages import AnomalyReport, DetectorState, RuptureState, SensorFrame
from schemas.robot import RobotSpec

log = logging.getLogger("services.detector")

# a frame with an intact muscle's d_j over this fraction of C is never folded into a later report:
# the learner's gate (its own sample is dropped) is DetectParams().gate_frac, the same 0.5
QUIET_FRAC = 0.5


def sample_rule(model: RmaeModel, params: OnlineParams) -> OnlineLearner:
    """An online learner that only selects samples: its threshold is never reached."""
    never = replace(params, n_thre=2**62, max_samples=max(params.n_data + 2, 64))
    return OnlineLearner(model.copy(), never)


@dataclass
class DetectorCore(ServiceCore):
    spec: RobotSpec
    params: DetectParams = field(default_factory=DetectParams)
    online: OnlineParams = field(default_factory=OnlineParams)
    verify_timeout_s: float = 15.0
    detector: AnomalyDetector | None = None
    rule: OnlineLearner | None = None
    flagged_at_s: float | None = None
    counts: Counter[str] = field(default_factory=Counter)
    guard: RuptureGuard | None = None
    stored: DetectorState | None = None  # a kept window waiting for the model and rupture state
    # a starting detector publishes no window until it has taken back the kept one (or heard
    # there is none): the model-store keeps the latest window it gets, so one published before
    # would replace the kept window; ``window_dirty``: a window to publish once released
    window_held: bool = False
    window_dirty: bool = False
    raised: list[int] = field(default_factory=list)  # muscles alarmed since the last verdict
    report_every: int = 1  # one report per this many quiet frames (every unquiet one is sent)
    _quiet_run: int = 0  # quiet frames since the last report
    _last_said: tuple[bool, bool] | None = None  # (quiet, model_ready) of the last report

    def __post_init__(self) -> None:
        if self.guard is None:
            self.guard = RuptureGuard.for_robot(self.spec)

    @property
    def state(self) -> RuptureState | None:
        return self.rupture

    def apply_model(self, model: RmaeModel) -> None:
        r = None if self.rupture is None else self.rupture.r
        if self.detector is None:
            self.detector = AnomalyDetector(model, self.params, r=r)
            self.rule = sample_rule(model, self.online)
        else:
            self.detector.set_model(model)
        self._load_stored()

    def hold_window(self) -> None:
        """Publish no window until ``release_window`` (the kept one is being asked for)."""
        self.window_held = True

    def release_window(self) -> None:
        """The kept window was asked for (answered, none kept, or no answer in time); a kept
        window still waiting for the model or the rupture state holds it until it is loaded."""
        if self.stored is None:
            self.window_held = False

    def adopt(self, state: DetectorState) -> bool:
        """Take a kept window (after a restart); loaded once the model and the rupture state
        it belongs to are here. False if the window is of another robot state."""
        if self.rupture is not None and state.rupture_version != self.rupture.version:
            self.counts["stored_window_refused"] += 1
            self.window_held = False
            return False
        self.stored = state
        self._load_stored()
        return True

    def _load_stored(self) -> None:
        st, det = self.stored, self.detector
        if st is None or det is None or self.rupture is None:
            return
        self.stored = None
        self.window_held = False
        if st.rupture_version != self.rupture.version or not st.tension_n:
            return  # another robot state, or nothing kept
        # samples taken since the start (frames came before the kept window) are newer: they
        # follow the kept ones, and the window keeps the latest
        own_f, own_l = det.samples()
        det.load_samples(np.vstack((st.tension_n, own_f)), np.vstack((st.length_mm, own_l)))
        self.window_dirty = True
        self.counts["stored_window_loaded"] += 1
        log.info(
            "anomaly model window of %d samples restored (ready: %s)", det.n_samples, det.ready
        )

    def window(self, t_ns: int) -> DetectorState | None:
        """The window as a message to keep (None before a model, or while held)."""
        det = self.detector
        if det is None or self.model_version is None:
            return None
        if self.window_held:
            self.window_dirty = True
            return None
        self.window_dirty = False
        f, l = det.samples()
        return DetectorState(
            t_ns=t_ns,
            model_version=self.model_version,
            rupture_version=self.rupture_version,
            tension_n=f.tolist(),
            length_mm=l.tolist(),
        )

    def apply_rupture(self, old: RuptureState | None, state: RuptureState) -> None:
        changed = robot_changed(old, state)
        assert self.guard is not None
        for number in self.raised:
            j = self.spec.muscle_index(number)
            if state.states[j] not in ("a", "b"):
                self.guard.clear(j)  # raised, and not found broken: quiet until it recovers
            else:
                self.guard.forget(j)
        self.raised = []
        moved = [i for i in new_breaks(old, state) if state.states[i] == "b"]
        if repairs(old, state) or moved:
            # a re-tensioned muscle, or a length origin moved, and the new plan that follows
            # leave a synergist slack for a moment
            self.guard.settle()
        if self.detector is not None:
            if changed:
                self.detector.reset()
                assert self.rule is not None
                self.rule.reset()
                self.counts["resets"] += 1
            self.detector.set_rupture(np.asarray(state.r, dtype=np.float32))
            self._resume()
        self.flagged_at_s = None
        self._load_stored()

    def _resume(self) -> None:
        assert self.detector is not None and self.rule is not None
        self.detector.resume()
        self.rule.resume()
        self.flagged_at_s = None

    def on_frame(self, frame: SensorFrame) -> list[BusMessage]:
        """The frame's anomaly report, and the window to keep when a sample joined it."""
        assert self.guard is not None
        t_s = frame.t_ns * 1e-9
        f, l = np.asarray(frame.tension_n), np.asarray(frame.length_mm)
        r = None if self.rupture is None else self.rupture.r
        seen = self.guard.check(f, r, l, frame.theta_rad)
        numbers = self.spec.muscles
        guard = [numbers[j].number for j in seen.raised]
        suspect = {numbers[j].number for j in seen.suspect}
        det, rule = self.detector, self.rule
        d, by_model, grew = [0.0] * self.spec.M, [], False
        if det is None or rule is None:
            self.counts["no_model"] += 1
        else:
            late = self.flagged_at_s is not None and t_s - self.flagged_at_s > self.verify_timeout_s
            if det.paused and late:
                log.warning("no verdict %.1f s after the flag: resuming", self.verify_timeout_s)
                self.counts["verify_timeouts"] += 1
                self._resume()
            check = det.check(f, l)
            d = [float(x) for x in check.d]
            by_model = [numbers[i].number for i in np.flatnonzero(check.flagged)]
            # the rule is paused with the detector, as the learner's is, so both pick the same
            # samples; a suspect frame's sample is taken by the rule and kept out of the window
            taken = frame.theta_rad is not None and rule.observe(frame.theta_rad, f, l).taken
            if taken and (suspect or by_model or guard):
                self.counts["samples_suspect"] += 1
            elif taken:
                # a sample too anomalous to join the anomaly model is counted, not absorbed
                grew = det.add_sample(f, l)
                self.counts["samples" if grew else "samples_gated"] += 1
        flagged = sorted(set(by_model) | set(guard))
        if flagged:
            self._flag(flagged, guard, t_s, d)
        ready = bool(det is not None and det.ready)
        kept = self.window(frame.t_ns) if grew or self.window_dirty else None
        if not self._worth_saying(flagged, suspect, d, r, ready):
            self.counts["reports_folded"] += 1
            return [] if kept is None else [kept]
        report = AnomalyReport(
            answers_seq=frame.seq,
            t_ns=frame.t_ns,
            d=d,
            flagged=flagged,
            threshold=self.params.c_thre,
            guard=guard,
            suspect=sorted(suspect | set(flagged)),
            model_ready=ready,
        )
        return [report] if kept is None else [report, kept]

    def _worth_saying(
        self, flagged: list[int], suspect: set[int], d: list[float], r: Any, ready: bool
    ) -> bool:
        """Whether this frame's report is sent: always unless quiet, and every
        ``report_every``-th quiet frame, or the first after a change."""
        rr = [1] * self.spec.M if r is None else r
        quiet = not flagged and not suspect and not over_gate(d, rr, self.params.c_thre, QUIET_FRAC)
        said = (quiet, ready)
        self._quiet_run = self._quiet_run + 1 if quiet else 0
        if quiet and said == self._last_said and self._quiet_run < self.report_every:
            return False
        self._last_said, self._quiet_run = said, 0
        return True

    def _flag(self, flagged: list[int], guard: list[int], t_s: float, d: list[float]) -> None:
        new = [n for n in flagged if n not in self.raised]
        self.raised = sorted(set(self.raised) | set(flagged))
        det, rule = self.detector, self.rule
        if det is not None and rule is not None and not det.paused:
            det.pause()
            rule.pause()
        if new:
            self.flagged_at_s = t_s
            self.counts["flags"] += 1
            self.counts["guard_flags" if set(new) <= set(guard) else "model_flags"] += 1
            log.info(
                "anomaly on %s at t=%.3f s (d=%s%s)",
                new,
                t_s,
                np.round(d, 1),
                f", guard {guard}" if guard else "",
            )

    def detail(self) -> dict[str, Any]:
        det = self.detector
        return {
            "guard_f_low_n": None if self.guard is None else self.guard.f_low_n,
            "raised": list(self.raised),
            "ready": bool(det is not None and det.ready),
            "min_samples": self.params.min_samples,
            "paused": bool(det is not None and det.paused),
            "n_samples": 0 if det is None else det.n_samples,
            **dict(self.counts),
        }
