"""The twin's true state against the gateway's limits, every plant step (simulated backends).

The arbiter limits what it writes; this looks at what the twin then holds and does, after each
step: the length command the twin's stiffness loop holds (inside the range, changed by at most
one period's rate step since the step before) and the true wire tensions (at most the largest
tension). It counts each limit exceeded and keeps the worst values, for the gateway's status:
what an experiment that throws extreme commands at the gateway reads as its verdict.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hw_gateway.safety import SafetyLimits

TOL = 1e-6  # float slack on the comparisons [mm, N]


@dataclass
class TruthMonitor:
    limits: SafetyLimits
    period_s: float
    steps: int = 0
    violations: dict[str, int] = field(default_factory=lambda: {"range": 0, "rate": 0,
                                                                "tension": 0})  # fmt: skip
    worst: dict[str, float] = field(default_factory=lambda: {"l_ref_mm": 0.0, "step_mm": 0.0,
                                                             "tension_n": 0.0})  # fmt: skip
    last_l_ref: np.ndarray | None = None

    def check(self, l_ref_mm: np.ndarray, tension_n: np.ndarray) -> None:
        lim = self.limits
        self.steps += 1
        self._worst("l_ref_mm", float(np.max(np.abs(l_ref_mm))))
        self._worst("tension_n", float(np.max(tension_n)))
        if np.any(l_ref_mm < lim.length_min_mm - TOL) or np.any(l_ref_mm > lim.length_max_mm + TOL):
            self.violations["range"] += 1
        if float(np.max(tension_n)) > lim.tension_max_n + TOL:
            self.violations["tension"] += 1
        if self.last_l_ref is not None:
            step = float(np.max(np.abs(l_ref_mm - self.last_l_ref)))
            self._worst("step_mm", step)
            if step > lim.rate_max_mm_per_s * self.period_s + TOL:
                self.violations["rate"] += 1
        self.last_l_ref = np.array(l_ref_mm, dtype=float)

    def forget_last(self) -> None:
        """The command moved with a new length origin (set_offset, a repair): no rate across."""
        self.last_l_ref = None

    def _worst(self, key: str, value: float) -> None:
        self.worst[key] = max(self.worst[key], round(value, 3))

    def status(self) -> dict[str, Any]:
        return {"steps": self.steps, "violations": dict(self.violations),
                "worst": dict(self.worst)}  # fmt: skip


def twin_of(plant: Any) -> Any:
    """The simulated twin behind a plant (the sim backend's), else None."""
    twin = getattr(plant, "twin", None)
    ok = twin is not None and hasattr(twin, "l_ref_mm") and hasattr(twin, "true_tensions_n")
    return twin if ok else None
