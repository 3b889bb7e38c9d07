"""Fixtures of the runtime tests: a Python router on a free loopback port, client settings."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from bus.router import free_tcp_endpoint, router
from bus.settings import ServiceSettings
from schemas.robot import RobotSpec
from schemas.testing import toy_robot


@pytest.fixture
def endpoint() -> Iterator[str]:
    ep = free_tcp_endpoint()
    with router([ep]):
        yield ep


@pytest.fixture
def make_settings(endpoint: str) -> Callable[..., ServiceSettings]:
    def make(**kw: object) -> ServiceSettings:
        return ServiceSettings(robot="toy", zenoh_connect=[endpoint], **kw)

    return make


@pytest.fixture
def spec() -> RobotSpec:
    return toy_robot(1, 3)
