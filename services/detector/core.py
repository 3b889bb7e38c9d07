"""The detector's core: the anomaly model from online-learning samples, d_j per sensor frame.

Samples are chosen by the online learner's own rule (stationary, far enough from the previous
sample), run here on the same frames, so detector and learner see the same samples without a
side channel. On a flag the model stops updating until a new rupture state arrives (or, so a lost
verdict cannot blind it forever, ``verify_timeout_s`` of plant time passes). A new (a) or (b),
or a muscle repaired, drops every sample; the model is rebuilt from new ones.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from bus.core import ServiceCore
from rmae.detector import AnomalyDetector
from rmae.model import RmaeModel
from rmae.online import OnlineLearner
from rmae.params import DetectParams, OnlineParams
from robot.rupture import robot_changed
from schemas.messages import AnomalyReport, RuptureState, SensorFrame
from schemas.robot import RobotSpec

log = logging.getLogger("services.detector")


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

    def apply_rupture(self, old: RuptureState | None, state: RuptureState) -> None:
        changed = robot_changed(old, state)
        if self.detector is not None:
            if changed:
                self.detector.reset()
                assert self.rule is not None
                self.rule.reset()
                self.counts["resets"] += 1
            self.detector.set_rupture(np.asarray(state.r, dtype=np.float32))
            self._resume()
        self.flagged_at_s = None

    def _resume(self) -> None:
        assert self.detector is not None and self.rule is not None
        self.detector.resume()
        self.rule.resume()
        self.flagged_at_s = None

    def on_frame(self, frame: SensorFrame) -> AnomalyReport | None:
        det = self.detector
        if det is None or self.rule is None:
            self.counts["no_model"] += 1
            return None
        t_s = frame.t_ns * 1e-9
        f, l = np.asarray(frame.tension_n), np.asarray(frame.length_mm)
        late = self.flagged_at_s is not None and t_s - self.flagged_at_s > self.verify_timeout_s
        if det.paused and late:
            log.warning("no verdict %.1f s after the flag: resuming", self.verify_timeout_s)
            self.counts["verify_timeouts"] += 1
            self._resume()
        # the rule is paused with the detector, as the learner's is, so both pick the same samples
        taken = frame.theta_rad is not None and self.rule.observe(frame.theta_rad, f, l).taken
        if taken:
            # a sample too anomalous to join the anomaly model is counted, not absorbed
            self.counts["samples" if det.add_sample(f, l) else "samples_gated"] += 1
        check = det.check(f, l)
        flagged = [self.spec.muscles[i].number for i in np.flatnonzero(check.flagged)]
        if flagged:
            det.pause()
            self.rule.pause()
            self.flagged_at_s = t_s
            self.counts["flags"] += 1
            log.info("anomaly on %s at t=%.3f s (d=%s)", flagged, t_s, np.round(check.d, 1))
        return AnomalyReport(
            answers_seq=frame.seq,
            t_ns=frame.t_ns,
            d=[float(x) for x in check.d],
            flagged=flagged,
            threshold=self.params.c_thre,
        )

    def detail(self) -> dict[str, Any]:
        det = self.detector
        return {
            "ready": bool(det is not None and det.ready),
            "paused": bool(det is not None and det.paused),
            "n_samples": 0 if det is None else det.n_samples,
            **dict(self.counts),
        }
