"""Plant backends, chosen by the ``kind`` tag of a pydantic discriminated union.

``BackendConfig`` validates any backend's configuration; ``config.build(spec)`` makes the plant.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import Field, TypeAdapter

from hw_gateway.backends.mirror import MirrorConfig, MirrorPlant
from hw_gateway.backends.sim import SimBackend, SimConfig

BackendConfig = Annotated[MirrorConfig | SimConfig, Field(discriminator="kind")]
BACKEND_KINDS: tuple[str, ...] = ("mirror", "sim")
_ADAPTER: TypeAdapter[MirrorConfig | SimConfig] = TypeAdapter(BackendConfig)


def make_backend_config(kind: str, **fields: Any) -> MirrorConfig | SimConfig:
    """Validate a backend configuration from its tag and fields (raises pydantic's error)."""
    return _ADAPTER.validate_python({"kind": kind, **fields})


def parse_backend_config(data: dict[str, Any] | str) -> MirrorConfig | SimConfig:
    if isinstance(data, str):
        return _ADAPTER.validate_json(data)
    return _ADAPTER.validate_python(data)


__all__ = [
    "BACKEND_KINDS",
    "BackendConfig",
    "MirrorConfig",
    "MirrorPlant",
    "SimBackend",
    "SimConfig",
    "make_backend_config",
    "parse_backend_config",
]
