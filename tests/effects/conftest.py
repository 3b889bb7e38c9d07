"""A short scripted run of the elbow twin (hold, flex, extend, hold) shared by the effect tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from schemas.robot import RobotSpec
from schemas.robots import load_robot
from sim_plant.effects import Effect, make_effect
from sim_plant.plant import SimPlant


@dataclass
class Run:
    theta: np.ndarray  # (T, D) read
    f: np.ndarray  # (T, M) read
    l: np.ndarray  # (T, M) read
    true_theta: np.ndarray
    true_f: np.ndarray
    true_l: np.ndarray
    plant: SimPlant

    def channels(self) -> np.ndarray:
        return np.hstack([self.theta, self.f, self.l])


@pytest.fixture(scope="session")
def elbow() -> RobotSpec:
    return load_robot("elbow1")


@pytest.fixture(scope="session")
def script(elbow: RobotSpec) -> np.ndarray:
    """l_ref (T, M): hold 0.5 s at 0.8 rad, move to 1.8 rad and back (0.8 s each), hold."""
    plant = SimPlant(elbow)
    a = plant.hold_command_mm(np.array([0.8]))
    b = plant.hold_command_mm(np.array([1.8]))
    s = np.linspace(0.0, 1.0, 80)[:, None]
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    return np.vstack([np.repeat(a[None], 50, 0), a + s * (b - a), np.repeat(b[None], 40, 0),
                      b + s * (a - b), np.repeat(a[None], 50, 0)])  # fmt: skip


def run_script(spec: RobotSpec, l_ref: np.ndarray, effects: list[Effect] | None = None) -> Run:
    plant = SimPlant(spec, effects=effects or [])
    plant.reset(theta_rad=np.array([0.8]))
    rows: list[list[np.ndarray]] = []
    for cmd in l_ref:
        r = plant.read()
        rows.append([r.theta_rad, r.tension_n, r.length_mm, plant.true_joint_angles(),
                     plant.true_tensions_n(), plant.true_muscle_lengths()])  # fmt: skip
        plant.set_length_command(cmd)
        plant.advance_period()
    cols = [np.array([row[k] for row in rows]) for k in range(6)]
    return Run(*cols, plant=plant)


@pytest.fixture(scope="session")
def nominal(elbow: RobotSpec, script: np.ndarray) -> Run:
    return run_script(elbow, script)


@pytest.fixture
def with_effect(elbow: RobotSpec, script: np.ndarray):
    def _run(name: str, **params: float) -> Run:
        return run_script(elbow, script, [make_effect(name, **params)])

    return _run
