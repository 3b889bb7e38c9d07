"""What a scenario does, as data: phases of joint targets, and the rupture to inject.

A scenario is a list of phases run in order. Each phase is a list of targets, each held for
``move_s`` (the controller drives there) and ``rest_s`` (at rest; the control error is taken at
its end). Learning phases use fresh random targets; the three evaluation phases reuse one seeded
set, so their errors compare like with like. The rupture phase keeps moving until the verifier
has answered, so the run waits on the system, not on a guess of how long it takes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from robot.postures import sample_postures
from schemas.messages import RuptureKind
from schemas.robot import RobotSpec

# the demo's targets keep 15 % of every range from its limits, wider than the experiments' 10 %
# (robot.postures): the extended end of elbow1 lies beyond what L_control reaches
DEMO_MARGIN_FRAC = 0.15

PhaseName = Literal[
    "learn", "before_rupture", "rupture", "after_rupture", "relearn", "after_relearning"
]
EVAL_PHASES = ("before_rupture", "after_rupture", "after_relearning")


class RuptureSpecError(ValueError):
    """A ``--rupture`` argument that is not ``MUSCLE:KIND[@T_S|@ready][:OFFSET_MM]`` for this
    robot."""


RUPTURE_SYNTAX = "MUSCLE:a|b|motor_off[@T_S|@ready][:OFFSET_MM]"


@dataclass(frozen=True)
class RuptureSpec:
    muscle: int
    kind: RuptureKind
    # plant time from the start of the scenario; None: once the detector's model is ready
    at_s: float | None = None
    offset_mm: float = 60.0
    # "random": at a seeded random moment of the learning, drawn by ``build_plan``
    when: Literal["at", "ready", "random"] = "ready"

    def __post_init__(self) -> None:
        if self.at_s is not None and self.when != "at":
            object.__setattr__(self, "when", "at")

    @classmethod
    def parse(cls, text: str, spec: RobotSpec) -> RuptureSpec:
        """``2:a`` (a random moment), ``2:a@60`` (at 60 s), ``2:a@ready`` (once the detector's
        anomaly model is ready), ``2:b:100`` (wire end 100 mm off), ``9:motor_off``."""
        m = re.fullmatch(
            r"(\d+):(a|b|motor_off)(?:@([0-9.]+|ready))?(?::(-?[0-9.]+))?", text.strip()
        )
        if not m:
            raise RuptureSpecError(f"--rupture {text!r}: expected {RUPTURE_SYNTAX}")
        number = int(m.group(1))
        if number not in spec.rupturable:
            raise RuptureSpecError(
                f"--rupture {text!r}: muscle #{number} is not rupturable on {spec.name} "
                f"(rupturable: {spec.rupturable})"
            )
        at = m.group(3)
        offset = float(m.group(4)) if m.group(4) else 60.0
        kind: RuptureKind = m.group(2)  # type: ignore[assignment]
        if at is None:
            return cls(number, kind, None, offset, "random")
        if at == "ready":
            return cls(number, kind, None, offset, "ready")
        return cls(number, kind, float(at), offset, "at")


@dataclass(frozen=True)
class Target:
    theta_ref_rad: tuple[float, ...]
    move_s: float
    rest_s: float


@dataclass
class Phase:
    name: PhaseName
    targets: list[Target] = field(default_factory=list)
    learning: bool = True


@dataclass
class ScenarioPlan:
    phases: list[Phase]
    rupture: RuptureSpec | None
    verify_timeout_s: float = 20.0

    def duration_s(self) -> float:
        return sum(t.move_s + t.rest_s for p in self.phases for t in p.targets)


def random_targets(
    spec: RobotSpec,
    n: int,
    rng: np.random.Generator,
    move_s: float,
    rest_s: float,
    margin_frac: float = DEMO_MARGIN_FRAC,
) -> list[Target]:
    """``n`` targets from the robot's posture sampler, ``margin_frac`` away from the limits."""
    thetas = sample_postures(spec, n, rng, margin_frac)
    return [Target(tuple(float(x) for x in th), move_s, rest_s) for th in thetas]


def build_plan(
    spec: RobotSpec,
    rupture: RuptureSpec | None,
    seed: int = 0,
    learn_s: float = 40.0,
    relearn_s: float = 120.0,
    eval_targets: int = 5,
    move_s: float = 2.0,
    rest_s: float = 0.5,
    learn_rest_s: float = 1.0,
) -> ScenarioPlan:
    """The demo's scenario: learn, evaluate, rupture, evaluate, relearn, evaluate."""
    rng = np.random.default_rng(seed)
    per_learn = move_s + learn_rest_s
    per_eval = move_s + rest_s
    if rupture is not None and rupture.when == "random":
        # anywhere from 1 s of learning to the default plan's cut: often before the detector's
        # anomaly model is ready (its own stream, so the targets stay the seed's)
        cut_rng = np.random.default_rng([seed, 1])
        at_s = eval_targets * per_eval + float(cut_rng.uniform(1.0, max(1.0, learn_s)))
        rupture = replace(rupture, at_s=round(at_s, 2), when="at")
    n_learn = max(0, round(learn_s / per_learn))
    if rupture is not None and rupture.at_s is not None:
        # whole targets that end before the cut: the evaluation before it is of the intact robot
        n_learn = int(max(0.0, rupture.at_s - eval_targets * per_eval) // per_learn)
    evals = random_targets(spec, eval_targets, rng, move_s, rest_s)
    phases = [
        Phase("learn", random_targets(spec, n_learn, rng, move_s, learn_rest_s)),
        Phase("before_rupture", list(evals), learning=False),
    ]
    if rupture is not None:
        # keep moving while detection and verification happen; the runner ends it on the verdict
        phases.append(Phase("rupture", random_targets(spec, 40, rng, move_s, learn_rest_s)))
        phases.append(Phase("after_rupture", list(evals), learning=False))
        n_re = max(1, round(relearn_s / per_learn))
        phases.append(Phase("relearn", random_targets(spec, n_re, rng, move_s, learn_rest_s)))
        phases.append(Phase("after_relearning", list(evals), learning=False))
    return ScenarioPlan(phases, rupture)
