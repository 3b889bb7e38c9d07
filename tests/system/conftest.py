"""Fixtures of the system tests: one initial model trained once, a model-store seeded with it.

Seeding the store is the documented path of a learner that starts without a model (it takes the
store's latest), so the tests skip the initial training without bypassing anything.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from bus.model_codec import encode_model
from rmae.training import train_initial
from robot.geometry import GeometricModel
from schemas.robots import load_robot
from services.model_store.store import ModelStore


@pytest.fixture(scope="session")
def elbow1_update():
    spec = load_robot("elbow1")
    model, _ = train_initial(spec.name, spec.D, spec.M, GeometricModel(spec).sample, show_bar=False)
    model.version = 1
    return encode_model(model, 0, "initial")


def seed_store(state_dir: Path, update) -> None:
    """Put ``update`` where the launcher's model-store volume keeps the latest model."""
    root = state_dir / "volumes" / "model-store-data" / "models"
    ModelStore(root, update.robot).save_latest(update)


# detector settings for short runs: 20 samples instead of 50 make the anomaly model ready sooner
FAST_ENV = {"RMAE_DETECTOR_MIN_SAMPLES": "20", "RMAE_DETECTOR_N_DATA": "20"}
