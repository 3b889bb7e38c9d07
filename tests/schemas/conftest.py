"""Fixtures of the schemas tests: two robot sizes."""

from __future__ import annotations

import pytest

from schemas.robot import RobotSpec
from schemas.testing import toy_robot


@pytest.fixture(params=[(1, 3), (5, 10)], ids=["D1M3", "D5M10"])
def spec(request: pytest.FixtureRequest) -> RobotSpec:
    return toy_robot(*request.param)
