"""One settings base for every process: defaults → config file → environment → explicit overrides.

Common fields read fixed variables (``RMAE_ROBOT``, ``RMAE_ZENOH_CONNECT``, ``RMAE_ZENOH_MODE``,
``RMAE_ZENOH_LISTEN``, ``RMAE_ZENOH_CONFIG``, ``RMAE_ZENOH_CREDENTIALS``,
``RMAE_ZENOH_TLS_ROOT_CA``, ``RMAE_LOCKSTEP``, ``RMAE_LOG_LEVEL``, ``RMAE_TRACE_FRAMES``); a
service's own fields read ``RMAE_<SERVICE>_<FIELD>``. The config file (JSON or YAML, keys = field
names) is ``RMAE_<SERVICE>_CONFIG_FILE`` or ``RMAE_CONFIG_FILE``, or ``load(config_file=...)``.

    class ControllerSettings(ServiceSettings):
        model_config = service_config("controller")
        gain: float = 1.0            # RMAE_CONTROLLER_GAIN

    settings = ControllerSettings.load()
"""

from __future__ import annotations

import contextvars
import json
import os
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import AliasChoices, Field, field_validator
from pydantic.fields import FieldInfo
from pydantic_settings import (
    BaseSettings,
    NoDecode,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
)

DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
_CONFIG_FILE: contextvars.ContextVar[Path | None] = contextvars.ContextVar("rmae_cfg", default=None)


class SettingsError(ValueError):
    """A config file or environment value that cannot be used."""


def service_config(service: str, **extra: Any) -> SettingsConfigDict:
    """The ``model_config`` of a service's settings: env prefix ``RMAE_<SERVICE>_``."""
    prefix = "RMAE_" + service.upper().replace("-", "_") + "_"
    config = SettingsConfigDict(
        env_prefix=prefix, extra="forbid", populate_by_name=True, frozen=True
    )
    config.update(extra)  # type: ignore[typeddict-item]
    return config


def _common(env: str, **kwargs: Any) -> Any:
    return Field(validation_alias=AliasChoices(env, env.removeprefix("RMAE_").lower()), **kwargs)


class ServiceSettings(BaseSettings):
    """Fields every process has. Subclass with ``model_config = service_config(name)``."""

    model_config = service_config("service")

    robot: str = _common("RMAE_ROBOT", default="elbow1", description="robot name / key prefix")
    zenoh_mode: Literal["client", "peer"] = _common("RMAE_ZENOH_MODE", default="client")
    zenoh_connect: Annotated[list[str], NoDecode] = _common(
        "RMAE_ZENOH_CONNECT",
        default_factory=lambda: [DEFAULT_ROUTER],
        description="router endpoints, comma separated in the environment",
    )
    zenoh_listen: Annotated[list[str], NoDecode] = _common(
        "RMAE_ZENOH_LISTEN", default_factory=list
    )
    zenoh_config: Path | None = _common(
        "RMAE_ZENOH_CONFIG", default=None, description="a zenoh JSON5 config file"
    )
    zenoh_credentials: Path | None = _common(
        "RMAE_ZENOH_CREDENTIALS",
        default=None,
        description="this process's bus identity: a JSON user/password file, mode 0600",
    )
    zenoh_tls_root_ca: Path | None = _common(
        "RMAE_ZENOH_TLS_ROOT_CA",
        default=None,
        description="PEM certificate a tls/ router's certificate must chain to",
    )
    lockstep: bool = _common("RMAE_LOCKSTEP", default=False, description="lock-step sim time")
    bus_rx: Literal["ring", "callback"] = _common(
        "RMAE_BUS_RX",
        default="ring",
        description="how subscriptions take samples: ring (a zenoh ring channel that the"
        " inbox's thread reads) or callback (zenoh's callback decodes, a worker handles)",
    )
    log_level: str = _common("RMAE_LOG_LEVEL", default="INFO")
    trace_frames: int = _common(
        "RMAE_TRACE_FRAMES",
        default=0,
        ge=0,
        description="keep this many per-frame timeline stamps for the profile (0: off)",
    )
    # processes start together and the gateway (MuJoCo, torch imports) can take many seconds on
    # a loaded machine before it serves the spec
    spec_wait_s: float = _common(
        "RMAE_SPEC_WAIT_S", default=60.0, gt=0.0, description="wait for the robot spec at start [s]"
    )

    @field_validator("zenoh_connect", "zenoh_listen", mode="before")
    @classmethod
    def _split(cls, value: Any) -> Any:
        if isinstance(value, str):
            text = value.strip()
            if text.startswith("["):
                return json.loads(text)
            return [p.strip() for p in text.split(",") if p.strip()]
        return value

    @classmethod
    def env_prefix(cls) -> str:
        return str(cls.model_config.get("env_prefix", ""))

    @classmethod
    def load(cls, config_file: str | Path | None = None, **overrides: Any) -> Any:
        """Build the settings: defaults, then the config file, then env, then ``overrides``."""
        path = config_file or os.environ.get(cls.env_prefix() + "CONFIG_FILE")
        path = path or os.environ.get("RMAE_CONFIG_FILE")
        token = _CONFIG_FILE.set(Path(path) if path else None)
        try:
            return cls(**overrides)
        finally:
            _CONFIG_FILE.reset(token)

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        return init_settings, env_settings, _FileSource(settings_cls)


class _FileSource(PydanticBaseSettingsSource):
    """Values from the JSON/YAML file chosen by ``ServiceSettings.load``."""

    def get_field_value(self, field: FieldInfo, field_name: str) -> tuple[Any, str, bool]:
        return None, field_name, False  # unused: __call__ returns the whole mapping

    def __call__(self) -> dict[str, Any]:
        path = _CONFIG_FILE.get()
        if path is None:
            return {}
        try:
            text = path.read_text()
            data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
        except (OSError, ValueError, yaml.YAMLError) as exc:
            raise SettingsError(f"config file {path}: {exc}") from exc
        if not isinstance(data, dict):
            raise SettingsError(f"config file {path}: top level must be a mapping")
        return {self._input_key(k): v for k, v in data.items()}

    def _input_key(self, name: str) -> str:
        # env values of common fields arrive under their alias; file values must match them
        field = self.settings_cls.model_fields.get(name)
        alias = field.validation_alias if field is not None else None
        if isinstance(alias, AliasChoices) and isinstance(alias.choices[0], str):
            return alias.choices[0]
        return name
