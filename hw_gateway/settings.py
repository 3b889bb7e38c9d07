"""The gateway's settings (env prefix ``RMAE_GATEWAY_``), on the shared settings base.

``RMAE_GATEWAY_BACKEND`` takes the backend as JSON, e.g. ``{"kind": "sim", "seed": 3}``.
"""

from __future__ import annotations

from pydantic import Field, field_validator

from bus.settings import ServiceSettings, service_config
from hw_gateway.backends import BackendConfig, SimConfig, parse_backend_config


class GatewaySettings(ServiceSettings):
    model_config = service_config("gateway")

    backend: BackendConfig = Field(default_factory=SimConfig, description="plant backend, by tag")
    rate_hz: float | None = Field(
        None, gt=0.0, description="sensor frames per second in real time; None: 1/period_s"
    )
    step_timeout_s: float = Field(
        0.05, gt=0.0, description="lock-step: longest wait for the command answering a frame [s]"
    )
    watchdog_timeout_s: float = Field(
        0.25, gt=0.0, description="plant time without an authority command before holding [s]"
    )
    duration_s: float | None = Field(None, gt=0.0, description="stop after this plant time [s]")

    @field_validator("backend", mode="before")
    @classmethod
    def _backend_json(cls, value: object) -> object:
        if isinstance(value, str):
            return parse_backend_config(value)
        return value
