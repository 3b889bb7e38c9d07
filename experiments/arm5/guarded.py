"""The learned anomaly detector with the model-free rupture guard beside it, as the running
system's detector service has them: a muscle is flagged when its Mahalanobis distance passes
C_detect_thre or when its tension has stayed under the guard's threshold for its alarm frames
(``robot.guard``). A dead motor or a slipped wire shows at once in the tension, whatever the
learned model's spread; the learned detector alone may take longer (or, with few samples in its
model, not see it at all)."""

from __future__ import annotations

import numpy as np

from rmae import AnomalyDetector
from rmae.detector import Detection
from robot.guard import RuptureGuard


class GuardedDetector:
    """What ``Elbow1.detect_and_verify`` asks of a detector (``check``, ``r``, ``params``), from
    the learned detector and a guard; ``raised_by`` names who flagged first."""

    def __init__(self, det: AnomalyDetector, guard: RuptureGuard) -> None:
        self.det, self.guard = det, guard
        self.params = det.params
        self.raised_by: str | None = None

    @property
    def r(self) -> np.ndarray:
        return self.det.r

    def check(self, f_n: np.ndarray, l_mm: np.ndarray) -> Detection:
        hit = self.det.check(f_n, l_mm)
        raised = self.guard.check(f_n, self.det.r).raised
        flagged = hit.flagged.copy()
        flagged[raised] = True
        if self.raised_by is None and flagged.any():
            by_guard, by_model = bool(raised), bool(hit.flagged.any())
            self.raised_by = "both" if by_guard and by_model else "guard" if by_guard else "model"
        return Detection(hit.d, flagged, hit.ready)
