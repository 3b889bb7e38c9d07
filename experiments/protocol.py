"""Lock-step motion primitives on a SimPlant: ramps of l_ref, rests, and per-frame observers.

Everything runs in one process on plant time: one sensor frame per control period, observers
(online learner, detector, logs) see every frame, nothing waits on a wall clock.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rmae import Controller, OnlineLearner, RmaeModel, predict
from robot.geometry import GeometricModel
from robot.postures import sample_postures
from sim_plant.plant import SimPlant

Observer = Callable[["Frame"], None]


@dataclass
class Frame:
    t_s: float
    theta_true_rad: np.ndarray
    theta_rad: np.ndarray
    f_n: np.ndarray
    l_mm: np.ndarray
    l_ref_mm: np.ndarray
    phase: str


@dataclass
class Log:
    """Frames of one run, as arrays on demand."""

    frames: list[Frame] = field(default_factory=list)

    def __call__(self, fr: Frame) -> None:
        self.frames.append(fr)

    def array(self, name: str) -> np.ndarray:
        return np.array([getattr(fr, name) for fr in self.frames])


class Rig:
    """A plant, the geometric model and the observers of the current run."""

    def __init__(self, plant: SimPlant, geo: GeometricModel) -> None:
        self.plant, self.geo, self.spec = plant, geo, plant.spec
        self.observers: list[Observer] = []
        # taps see every frame of every run (observers are the current run's and get replaced)
        self.taps: list[Observer] = []
        self.reading = plant.read()

    def frame(self, phase: str) -> Frame:
        self.reading = self.plant.advance_period()
        r = self.reading
        fr = Frame(
            self.plant.time_s,
            self.plant.true_joint_angles(),
            r.theta_rad,
            r.tension_n,
            r.length_mm,
            self.plant.l_ref_mm,
            phase,
        )
        for obs in (*self.observers, *self.taps):
            obs(fr)
        return fr

    def ramp(self, l_target_mm: np.ndarray, duration_s: float, phase: str) -> None:
        """Send l_ref linearly from the current command to the target over ``duration_s``."""
        start = self.plant.l_ref_mm
        n = max(1, round(duration_s / self.spec.control.period_s))
        for k in range(1, n + 1):
            self.plant.set_length_command(start + (l_target_mm - start) * (k / n))
            self.frame(phase)

    # rmae.PlantLike, so rmae.run_pull_test drives the twin frame by frame ("verify" frames)
    def read_sensors(self) -> tuple[np.ndarray, np.ndarray]:
        rd = self.plant.read()
        return rd.tension_n, rd.length_mm

    def send_length(self, i: int, l_ref_mm: float) -> None:
        cmd = self.plant.l_ref_mm
        cmd[i] = l_ref_mm
        self.plant.set_length_command(cmd)

    def wait_period(self) -> None:
        self.frame("verify")

    def rest(self, duration_s: float, phase: str = "rest") -> None:
        for _ in range(max(1, round(duration_s / self.spec.control.period_s))):
            self.frame(phase)

    def control_to(self, ctl: Controller, theta_ref_rad: np.ndarray, duration_s: float) -> None:
        tau = self.geo.tau_ref_nm(theta_ref_rad[None])[0]
        res = ctl.solve(theta_ref_rad, self.reading.tension_n, tau)
        self.ramp(res.l_ref_mm, duration_s, "control")

    def random_tension_to(
        self, model: RmaeModel, theta_rad: np.ndarray, f_n: np.ndarray, duration_s: float
    ) -> None:
        l_mm = predict(model, "i", theta_rad=theta_rad, f_n=f_n).l_mm
        self.ramp(l_mm, duration_s, "random_tension")


def online_learning_run(
    rig: Rig,
    ctl: Controller,
    learner: OnlineLearner,
    duration_s: float,
    rng: np.random.Generator,
    f_range_n: tuple[float, float],
) -> None:
    """The paper's learning motion: per random θ, controller 2 s, rest 0.5 s, random-tension
    command 1 s, rest 0.5 s; repeated for ``duration_s`` of plant time."""
    t_end = rig.plant.time_s + duration_s
    while rig.plant.time_s < t_end:
        theta = sample_postures(rig.spec, 1, rng)[0]
        rig.control_to(ctl, theta, 2.0)
        rig.rest(0.5)
        f = rng.uniform(*f_range_n, size=rig.spec.M)
        rig.random_tension_to(learner.model, theta, f, 1.0)
        rig.rest(0.5)


def evaluation_run(
    rig: Rig, ctl: Controller, targets: np.ndarray, move_s: float = 2.0, rest_s: float = 0.5
) -> np.ndarray:
    """Controller to each target over move_s, rest rest_s; |θ_ref − θ| at the end of each rest."""
    errors = []
    for theta in targets:
        rig.control_to(ctl, theta, move_s)
        rig.rest(rest_s)
        errors.append(float(np.linalg.norm(theta - rig.plant.true_joint_angles())))
    return np.array(errors)


def random_targets(rig: Rig, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` targets from the robot's posture sampler (the paper: 'within the joint angle
    range')."""
    return sample_postures(rig.spec, n, rng)
