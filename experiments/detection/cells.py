"""The detection matrix's cells: when a cut is made, on which muscle, and what it found."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from schemas.messages import RuptureKind

When = Literal[
    "ready_1s", "warmup", "built", "update", "relearning", "detector_restart", "learner_restart",
    "settling",
]  # fmt: skip
WHENS: tuple[When, ...] = (
    "ready_1s", "warmup", "built", "update", "relearning", "detector_restart", "learner_restart"
)  # fmt: skip
# cut times run only when named (--when): ``settling`` cuts 0.5 s after the previous cell's
# repair, inside the guard's 2 s of settling (robot.guard), to measure that window
EXTRA_WHENS: tuple[When, ...] = ("settling",)
SETTLING_CUT_S = 0.5
RESTARTED = {"detector_restart": "detector", "learner_restart": "learner"}


@dataclass
class Cell:
    muscle: int
    kind: RuptureKind
    when: When
    mode: str = "lockstep"
    offset_mm: float = 57.0  # (b): the paper's #8 caught 57 mm short of l_ref
    # joints held at these angles [rad] by the motion before the cut, which waits until they are
    # there (the paper takes #8's end point off with the elbow bent)
    bend: dict[str, float] = field(default_factory=dict)
    # filled in by the run
    injected_t_s: float | None = None
    detected_t_s: float | None = None
    raised_by: str = ""
    verdict: str | None = None
    rupture_version: int | None = None
    versions: dict[str, int | None] = field(default_factory=dict)
    learned_without_r: int | None = None
    learned_without_r_after_s: list[float] = field(default_factory=list)
    reinit_error_mm: float | None = None
    detector_ready_at_cut: bool | None = None
    bend_closest_rad: float | None = None  # the nearest the bent joints came while it waited
    bend_trim_rad: dict[str, float] = field(default_factory=dict)  # added to their targets
    error: str | None = None

    def result(self) -> dict[str, Any]:
        latency = None
        if self.detected_t_s is not None and self.injected_t_s is not None:
            latency = round(self.detected_t_s - self.injected_t_s, 3)
        want = self.rupture_version
        return {
            "muscle": self.muscle,
            "kind": self.kind,
            "when": self.when,
            "mode": self.mode,
            "bend": dict(self.bend),
            "detected": self.detected_t_s is not None,
            "latency_s": latency,
            "verdict": self.verdict,
            "raised_by": self.raised_by,
            # every service on one rupture-state version, the verdict's or a later one (a (c)
            # of a synergist the verdict left slack for a moment)
            "versions_ok": bool(
                want is not None
                and len(set(self.versions.values())) == 1
                and all(v is not None and v >= want for v in self.versions.values())
            ),
            "learned_without_r": self.learned_without_r,
            "learned_without_r_after_s": list(self.learned_without_r_after_s),
            "reinit_error_mm": self.reinit_error_mm,
            "detector_ready_at_cut": self.detector_ready_at_cut,
            "bend_closest_rad": self.bend_closest_rad,
            "bend_trim_rad": dict(self.bend_trim_rad),
            "injected_t_s": self.injected_t_s,
            "error": self.error,
        }
