"""Shared fixtures: one model trained once per test session on the analytic stand-in."""

from __future__ import annotations

import numpy as np
import pytest

from rmae import InitParams, RmaeModel, TrainReport, blas_threads, train_initial
from tests.rmae import rmae_standin as standin


@pytest.fixture(scope="session", autouse=True)
def _one_blas_thread() -> None:
    blas_threads(1)  # tiny matrices: threads only cost time


@pytest.fixture(scope="session")
def trained() -> tuple[RmaeModel, TrainReport]:
    # fewer samples than the default: enough for the algorithm tests, a few seconds to train
    # the default training (~15 s on an idle core); test_initial_training checks its errors
    params = InitParams()
    return train_initial(
        "standin", standin.D, standin.M, standin.sample, params, seed=1, show_bar=False
    )


@pytest.fixture(scope="session")
def model(trained: tuple[RmaeModel, TrainReport]) -> RmaeModel:
    return trained[0]


@pytest.fixture
def fresh(model: RmaeModel) -> RmaeModel:
    """A copy the test may change."""
    return model.copy()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
