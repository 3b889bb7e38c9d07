"""The estimator's core: θ_est per sensor frame with the configured method, aware of r.

Method "plain" ignores r (the paper's estimator w/o r); "A" and "A_prime" use it. A new model or
rupture state replaces the estimator's state; a stale version is ignored.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from bus.core import ServiceCore
from rmae.estimator import Estimator
from rmae.model import RmaeModel
from rmae.params import EstimateParams
from schemas.messages import Estimate, RuptureState, SensorFrame
from schemas.robot import RobotSpec

Method = Literal["plain", "A", "A_prime"]


@dataclass
class EstimatorCore(ServiceCore):
    spec: RobotSpec
    method: Method = "A_prime"
    params: EstimateParams = field(default_factory=EstimateParams)
    estimator: Estimator | None = None
    r: np.ndarray | None = None

    def apply_model(self, model: RmaeModel) -> None:
        if self.estimator is None:
            self.estimator = Estimator(model, self.method, r=self.r, params=self.params)
        else:
            self.estimator.set_model(model)

    def apply_rupture(self, old: RuptureState | None, state: RuptureState) -> None:
        self.r = np.asarray(state.r, dtype=np.float32)
        if self.estimator is not None:
            self.estimator.set_rupture(self.r)
            self.estimator.reset()

    def detail(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "a_prime_start": self.params.a_prime_start,
            "a_prime_period_s": self.params.a_prime_period_s,
            **self.ignored,
        }

    def on_frame(self, frame: SensorFrame) -> Estimate | None:
        if self.estimator is None:
            self.ignored["no_model"] += 1
            return None
        theta = self.estimator.estimate(
            np.asarray(frame.tension_n), np.asarray(frame.length_mm), t_s=frame.t_ns * 1e-9
        )
        return Estimate(
            answers_seq=frame.seq,
            t_ns=frame.t_ns,
            theta_est_rad=[float(x) for x in np.asarray(theta).reshape(-1)],
            method=self.method,
        )
