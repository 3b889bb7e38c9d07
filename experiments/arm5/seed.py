"""The paper's arm experiments on the arm5 twin with hidden physical effects, one seed.

The paper ran them on Musashi's real left arm, whose geometric model is badly wrong (0.78 rad
of estimation error before online learning). arm5's nominal twin is too close to its own
geometric model for that, so the twin here carries a fixed set of effects from the effect
registry that the geometric model lacks (``HIDDEN``: joint friction, elastic hysteresis, routing
friction and encoder offsets on several muscles). RMAE starts from the geometric model, as in
the paper; a second row starts from the twin that ``rmae gap find`` corrected from a recording
of the same hidden effects (``corrected_samples``).

Per seed, the protocol of ``experiments.elbow1`` with the paper's arm settings: 7 evaluation
targets, each sent over 3 s then 0.5 s of rest; #9 breaks with its motor current off (the wire
stays on, the joint back-drives the motor). Detection: #9's wire cut (a), #8's end point taken
off by 57 mm with the elbow bent (b), and #9's motor switched off, each half way through a
motion; the peak tensions of #8 and #9 during the learning runs and in the pull tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from experiments.arm5.guarded import GuardedDetector
from experiments.elbow1 import Config as Elbow1Config
from experiments.elbow1 import Elbow1
from experiments.protocol import Frame
from rmae import AnomalyDetector, DetectParams, InitParams, RmaeModel
from robot.guard import RuptureGuard
from sim_plant.effects import Effect, make_effect
from sim_plant.plant import SimPlant

# What the real arm has and the geometric model lacks, with magnitudes of an arm this size:
# bearing friction of a few tenths of N m per joint, a few N of route friction on the longest
# route (the biceps over two wraps), a hysteresis loop of ±5 N in the elbow flexors' elastic
# elements, and length-encoder origins 10–25 mm off on five muscles (wires re-spooled or zeroed
# off the nominal posture).
HIDDEN: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = (
    ("joint_friction", (("friction_nm", 0.3),)),
    ("routing_friction", (("muscle", 7), ("friction_n", 4.0))),
    ("elastic_hysteresis", (("muscle", 8), ("force_n", 5.0))),
    ("elastic_hysteresis", (("muscle", 9), ("force_n", 5.0))),
    ("encoder_offset", (("muscle", 1), ("offset_mm", 15.0))),
    ("encoder_offset", (("muscle", 4), ("offset_mm", -20.0))),
    ("encoder_offset", (("muscle", 6), ("offset_mm", 12.0))),
    ("encoder_offset", (("muscle", 7), ("offset_mm", 25.0))),
    ("encoder_offset", (("muscle", 10), ("offset_mm", -18.0))),
)

Samples = tuple[np.ndarray, np.ndarray, np.ndarray]


def hidden_effects(hidden: tuple[tuple[str, tuple[tuple[str, float], ...]], ...]) -> list[Effect]:
    """Fresh effect instances (they keep state, e.g. hysteresis) of a ``HIDDEN``-shaped list."""
    return [make_effect(name, **dict(params)) for name, params in hidden]


def describe_hidden(
    hidden: tuple[tuple[str, tuple[tuple[str, float], ...]], ...],
) -> list[dict[str, Any]]:
    """The hidden effects as written in results.json and report.md."""
    return [e.describe() for e in hidden_effects(hidden)]


@dataclass(frozen=True)
class Config(Elbow1Config):
    ol_duration_s: float = 240.0
    n_targets: int = 7  # the paper's arm evaluation: 7 random targets, each sent over 3 s
    eval_move_s: float = 3.0
    rupture_number: int = 9
    # the paper's tables: "#9 is ruptured (the current of the motor is set to zero)"
    rupture_kind: str = "motor_off"
    hidden: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = HIDDEN
    # the detection motions bend the elbow (E-p) this far, as the paper's #8 case does
    detect_elbow_rad: float = 1.4
    detect_cases: tuple[tuple[str, int, str], ...] = (
        ("a", 9, "a"),
        ("b", 8, "b"),
        ("motor_off", 9, "motor_off"),
    )  # (case name, muscle number, rupture kind)
    corrected_programs: int = 6  # excitation programs of the corrected twin sampled for RMAE
    detect: DetectParams = field(default_factory=DetectParams)

    @classmethod
    def quick(cls) -> Config:
        return cls(
            is_quick=True,
            ol_duration_s=40.0,
            n_targets=3,
            init=InitParams(n_samples=20000, epochs=40),
            detect=DetectParams(min_samples=10),
            detect_cases=(("motor_off", 9, "motor_off"), ("b", 8, "b")),
            corrected_programs=4,
        )


class Arm5(Elbow1):
    """One seed on arm5; ``run()`` returns its metrics. ``samples`` (θ, f, l rows of a twin)
    replaces the geometric model's samples in the initial training (the corrected-twin row)."""

    robot = "arm5"
    cfg: Config

    def __init__(self, seed: int, cfg: Config, samples: Samples | None = None) -> None:
        self.samples = samples
        super().__init__(seed, cfg)
        self.peaks: dict[str, np.ndarray] = {}
        self._tag = "other"
        self.rig.taps.append(self._peak)
        self.out["hidden_effects"] = describe_hidden(cfg.hidden)
        self.out["rupture_kind"] = cfg.rupture_kind
        self.out["init"] = "geometric" if samples is None else "corrected_twin"

    def make_plant(self, seed: int) -> SimPlant:
        return SimPlant(
            self.spec, effects=hidden_effects(self.cfg.hidden), noise=self.cfg.noise, seed=seed
        )

    def _peak(self, fr: Frame) -> None:
        for tag in (self._tag, self._tag + "_pull") if fr.phase == "verify" else (self._tag,):
            peak = self.peaks.setdefault(tag, np.zeros(self.spec.M))
            np.maximum(peak, fr.f_n, out=peak)

    def _reset(self, rupture: bool) -> None:
        if self.cfg.rupture_kind != "motor_off":
            super()._reset(rupture)
            return
        self.plant.reset()
        if rupture:
            self.plant.rupture(self.cfg.rupture_number, "motor_off")
        self.rig.reading = self.plant.read()

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
        if self.samples is None:
            return super().sample(n, rng)
        idx = rng.integers(0, len(self.samples[0]), size=n)
        return tuple(a[idx] for a in self.samples)

    def learn(
        self,
        model: RmaeModel,
        rupture: bool,
        with_r: bool,
        tag: str,
        detector: AnomalyDetector | None = None,
        store: Samples | None = None,
    ) -> RmaeModel:
        self._tag = tag  # the peak tensions of this run go under its tag
        try:
            return super().learn(model, rupture, with_r, tag, detector, store)
        finally:
            self._tag = "other"

    def _bent(self, theta: np.ndarray) -> np.ndarray:
        out = theta.copy()
        out[self.spec.joint_names.index("E-p")] = self.cfg.detect_elbow_rad
        return out

    def detection(
        self,
        model: RmaeModel,
        det: AnomalyDetector,
        cases: tuple[tuple[str, int, str], ...] | None = None,
    ) -> dict[str, Any]:
        """Each detection case (default ``cfg.detect_cases``) from the intact learned model and
        its detector."""
        postures = (self._bent(self.targets[0]), self._bent(self.targets[1 % len(self.targets)]))
        out: dict[str, Any] = {}
        for name, number, kind in self.cfg.detect_cases if cases is None else cases:
            guarded = GuardedDetector(det, RuptureGuard.for_control(self.spec.control))
            self._tag = f"detect_{name}"
            # the duck-typed detector: check, r and params are all detect_and_verify reads
            res = self.detect_and_verify(
                model, cast(AnomalyDetector, guarded), kind, number=number, postures=postures
            )
            self._tag = "other"
            whole = self.peaks.pop(f"detect_{name}")
            pull = self.peaks.pop(f"detect_{name}_pull", np.zeros(self.spec.M))
            res.update(muscle=number, kind=kind, raised_by=guarded.raised_by)
            res["peak_tension_n"] = float(pull[self.spec.muscle_index(number)])  # in its pull
            res["peak_tension_8_9_n"] = {
                str(n): float(whole[self.spec.muscle_index(n)]) for n in (8, 9)
            }
            out[name] = res
        return out

    def peak_tensions(self) -> dict[str, dict[str, float]]:
        """#8's and #9's peak tension reading [N] per learning run."""
        return {
            tag: {str(n): float(p[self.spec.muscle_index(n)]) for n in (8, 9)}
            for tag, p in self.peaks.items()
            if tag.startswith("ol_")
        }

    def intact_cells(self, model0: RmaeModel) -> None:
        """The corrected-twin row: before and after the intact online learning run, where
        online learning does the work the gap workflow may have done in advance."""
        self.evaluate("no_rupture_before_ol", model0, rupture=False)
        model1 = self.learn(model0, rupture=False, with_r=False, tag="ol_intact")
        self.evaluate("no_rupture_after_ol", model1, rupture=False)

    def run(self) -> dict[str, Any]:
        if self.samples is not None:
            self.intact_cells(self.initial_model())
        else:
            model1, det = self.tables(self.initial_model())
            det.resume()
            self.out["detection"].update(self.detection(model1, det))
        self.out["peak_tension_n"] = self.peak_tensions()
        self.out["seed"] = self.seed
        return self.out
