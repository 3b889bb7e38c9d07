"""Plant backends, chosen by the ``kind`` tag of a pydantic discriminated union.

``BackendConfig`` validates any backend's configuration; ``config.build(spec)`` makes the plant.
``BACKEND_KINDS`` are the kinds that build from their defaults alone; ``ros2`` needs a robot on the
ROS graph and ``replay`` a recording, so they are in ``EXTERNAL_BACKEND_KINDS``.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import Field, TypeAdapter

from hw_gateway.backends.mirror import MirrorConfig, MirrorPlant
from hw_gateway.backends.replay import ReplayConfig, ReplayPlant
from hw_gateway.backends.sim import SimBackend, SimConfig
from hw_gateway.ros2.config import Ros2Config

AnyBackendConfig = MirrorConfig | SimConfig | Ros2Config | ReplayConfig
BackendConfig = Annotated[AnyBackendConfig, Field(discriminator="kind")]
BACKEND_KINDS: tuple[str, ...] = ("mirror", "sim")
EXTERNAL_BACKEND_KINDS: tuple[str, ...] = ("ros2", "replay")
_ADAPTER: TypeAdapter[AnyBackendConfig] = TypeAdapter(BackendConfig)


def make_backend_config(kind: str, **fields: Any) -> AnyBackendConfig:
    """Validate a backend configuration from its tag and fields (raises pydantic's error)."""
    return _ADAPTER.validate_python({"kind": kind, **fields})


def parse_backend_config(data: dict[str, Any] | str) -> AnyBackendConfig:
    if isinstance(data, str):
        return _ADAPTER.validate_json(data)
    return _ADAPTER.validate_python(data)


__all__ = [
    "BACKEND_KINDS",
    "EXTERNAL_BACKEND_KINDS",
    "AnyBackendConfig",
    "BackendConfig",
    "MirrorConfig",
    "MirrorPlant",
    "ReplayConfig",
    "ReplayPlant",
    "Ros2Config",
    "SimBackend",
    "SimConfig",
    "make_backend_config",
    "parse_backend_config",
]
