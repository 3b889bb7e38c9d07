"""Fixtures for the twin tests: every test that takes ``robot`` runs on both shipped twins."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.robot import RobotSpec
from schemas.robots import load_robot
from sim_plant.plant import SimPlant

ROBOTS = ["elbow1", "arm5"]


@pytest.fixture(params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.fixture
def spec(robot: str) -> RobotSpec:
    return load_robot(robot)


@pytest.fixture
def plant(spec: RobotSpec) -> SimPlant:
    return SimPlant(spec, seed=3)


def hold(plant: SimPlant, seconds: float) -> None:
    for _ in range(round(seconds / plant.spec.control.period_s)):
        plant.advance_period()


def inner_targets(spec: RobotSpec, n: int, seed: int) -> np.ndarray:
    """n holdable postures in the inner 80 % of the joint ranges (the runner's random targets)."""
    from sim_plant.runner import random_targets

    return random_targets(spec, n, np.random.default_rng(seed))
