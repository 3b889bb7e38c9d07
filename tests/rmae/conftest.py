"""Shared fixtures: one model trained once per test session on the analytic stand-in."""

from __future__ import annotations

import numpy as np
import pytest
import rmae_standin as standin

from rmae import InitParams, RmaeModel, train_initial


@pytest.fixture(scope="session")
def trained() -> tuple[RmaeModel, object]:
    # fewer samples than the default: enough for the algorithm tests, a few seconds to train
    params = InitParams(n_samples=12000, epochs=40)
    return train_initial(
        "standin", standin.D, standin.M, standin.sample, params, seed=1, show_bar=False
    )


@pytest.fixture(scope="session")
def model(trained: tuple[RmaeModel, object]) -> RmaeModel:
    return trained[0]


@pytest.fixture
def fresh(model: RmaeModel) -> RmaeModel:
    """A copy the test may change."""
    return model.copy()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
