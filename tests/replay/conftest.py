"""Fixtures of the replay tests: a short MuJoCo recording (``rmae sim run``'s runner) and plants."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from hw_gateway.backends import make_backend_config
from hw_gateway.backends.replay import ReplayPlant
from schemas import load_robot
from schemas.robot import RobotSpec


@pytest.fixture(scope="session")
def elbow1() -> RobotSpec:
    return load_robot("elbow1")


@pytest.fixture(scope="session")
def recording(tmp_path_factory: pytest.TempPathFactory, elbow1: RobotSpec) -> Path:
    """1.5 s of the twin holding two postures, recorded as ``rmae sim run`` records it."""
    from sim_plant.runner import random_targets, run_recording

    out = tmp_path_factory.mktemp("replay") / "twin.mcap"
    targets = random_targets(elbow1, 2, np.random.default_rng(3))
    run_recording(elbow1, targets, duration_s=1.5, out=out, hold_s=0.75)
    return out


@pytest.fixture
def make_replay(elbow1: RobotSpec, recording: Path) -> Iterator[Callable[..., ReplayPlant]]:
    made: list[ReplayPlant] = []

    def _make(**overrides: object) -> ReplayPlant:
        fields = {"path": recording, "rate_factor": None, **overrides}
        plant = make_backend_config("replay", **fields).build(elbow1)
        assert isinstance(plant, ReplayPlant)
        made.append(plant)
        return plant

    yield _make
    for p in made:
        p.shutdown()
