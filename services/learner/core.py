"""The learner's core: online learning from sensor frames, and what pauses or resets it.

It owns the one model every other service follows; ``on_frame`` returns True when an update
changed it (the shell then publishes it, so versions only grow). An anomaly pauses learning; a
new rupture state resumes it, switching to L'_online with the new r, and a new (a) or (b) first
drops every accumulated sample (they describe a robot that no longer exists).
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from rmae.model import RmaeModel
from rmae.online import OnlineLearner
from rmae.params import OnlineParams
from schemas.messages import AnomalyReport, JointTarget, RuptureState, SensorFrame
from schemas.robot import RobotSpec
from services.detector.core import new_breaks

log = logging.getLogger("services.learner")


@dataclass
class LearnerCore:
    spec: RobotSpec
    params: OnlineParams = field(default_factory=OnlineParams)
    verify_timeout_s: float = 15.0
    learner: OnlineLearner | None = None
    state: RuptureState | None = None
    paused_at_s: float | None = None
    counts: Counter[str] = field(default_factory=Counter)
    last_loss: float | None = None
    # (t_ns, learning allowed) of recent targets: targets marked "evaluation" hold learning off,
    # as the paper's evaluation runs do
    target_modes: list[tuple[int, bool]] = field(default_factory=list)

    @property
    def model(self) -> RmaeModel | None:
        return None if self.learner is None else self.learner.model

    def set_model(self, model: RmaeModel, version: int | None = None) -> RmaeModel:
        """Start from ``model`` (trained, loaded or restored); ``version`` overrides its own."""
        if version is not None:
            model.version = version
        r = None if self.state is None else self.state.r
        if self.learner is None:
            self.learner = OnlineLearner(model, self.params, r=r)
        else:
            self.learner.set_model(model)
            if r is not None:
                self.learner.set_rupture(np.asarray(r, dtype=np.float32))
        return model

    def on_anomaly(self, report: AnomalyReport) -> None:
        if report.flagged and self.learner is not None and not self.learner.paused:
            self.learner.pause()
            self.paused_at_s = report.t_ns * 1e-9
            self.counts["pauses"] += 1
            log.info("anomaly on %s: online learning paused", report.flagged)

    def on_rupture(self, state: RuptureState) -> bool:
        if self.state is not None and state.version <= self.state.version:
            return False
        broke = new_breaks(self.state, state)
        self.state = state
        if self.learner is not None:
            if broke:
                self.learner.reset()
                self.counts["resets"] += 1
            self.learner.set_rupture(np.asarray(state.r, dtype=np.float32))
            self.learner.resume()
        self.paused_at_s = None
        return True

    def on_target(self, target: JointTarget) -> None:
        self.target_modes.append((target.t_ns, target.source != "evaluation"))
        self.target_modes.sort()
        del self.target_modes[:-16]

    def learning_allowed(self, t_ns: int) -> bool:
        allowed = True
        for t, ok in self.target_modes:
            if t > t_ns:
                break
            allowed = ok
        return allowed

    def on_frame(self, frame: SensorFrame) -> bool:
        lrn = self.learner
        if lrn is None or frame.theta_rad is None:
            return False
        if not self.learning_allowed(frame.t_ns):
            self.counts["evaluation_frames"] += 1
            return False
        t_s = frame.t_ns * 1e-9
        if (
            lrn.paused
            and self.paused_at_s is not None
            and t_s - self.paused_at_s > self.verify_timeout_s
        ):
            log.warning("no verdict %.1f s after the anomaly: resuming", self.verify_timeout_s)
            lrn.resume()
            self.paused_at_s = None
            self.counts["verify_timeouts"] += 1
        res = lrn.observe(frame.theta_rad, frame.tension_n, frame.length_mm)
        if res.taken:
            self.counts["samples"] += 1
        if res.updated:
            self.counts["updates"] += 1
            self.last_loss = res.loss
        return res.updated

    def detail(self) -> dict[str, object]:
        lrn = self.learner
        return {
            "paused": bool(lrn is not None and lrn.paused),
            "n_samples": 0 if lrn is None else lrn.n_samples,
            "anchor": self.params.anchor_kind,
            "rupture_aware": bool(lrn is not None and not lrn.r.all()),
            "last_loss": self.last_loss,
            **dict(self.counts),
        }
