"""Every backend kind is in the union, and compose.yaml's gateways configure valid backends."""

from __future__ import annotations

import typing
from pathlib import Path

import pytest

from hw_gateway.backends import (
    BACKEND_KINDS,
    EXTERNAL_BACKEND_KINDS,
    AnyBackendConfig,
    make_backend_config,
)
from hw_gateway.settings import GatewaySettings
from launcher.compose import load

REPO = Path(__file__).parents[2]


def test_kinds_match_the_union():
    tags = {cls.model_fields["kind"].default for cls in typing.get_args(AnyBackendConfig)}
    assert tags == set(BACKEND_KINDS) | set(EXTERNAL_BACKEND_KINDS)
    assert not set(BACKEND_KINDS) & set(EXTERNAL_BACKEND_KINDS)
    for kind in BACKEND_KINDS:  # these build from their defaults alone
        assert make_backend_config(kind).kind == kind


@pytest.mark.parametrize(("service", "kind"), [("gateway-sim", "sim"), ("gateway-hw", "ros2")])
def test_compose_gateways_validate(service, kind, monkeypatch):
    (gw,) = [s for s in load(REPO / "compose.yaml", {}) if s.name == service]
    for key, value in gw.environment.items():
        monkeypatch.setenv(key, value)
    assert GatewaySettings.load().backend.kind == kind


def test_an_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="does not match any of the expected tags"):
        make_backend_config("teleport")
