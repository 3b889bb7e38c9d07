"""Fixtures of the gateway tests: the robots, and a factory for every plant backend that exists."""

from __future__ import annotations

import pytest

from hw_gateway.backends import BACKEND_KINDS, make_backend_config
from schemas import load_robot


@pytest.fixture(scope="session")
def elbow1():
    return load_robot("elbow1")


@pytest.fixture(params=BACKEND_KINDS)
def backend_kind(request):
    return request.param


@pytest.fixture
def make_plant(elbow1, backend_kind):
    made = []

    def _make(**overrides):
        plant = make_backend_config(backend_kind, **overrides).build(elbow1)
        made.append(plant)
        return plant

    yield _make
    for p in made:
        p.shutdown()


@pytest.fixture
def endpoint():
    from bus.router import free_tcp_endpoint, router

    ep = free_tcp_endpoint()
    with router([ep]):
        yield ep
