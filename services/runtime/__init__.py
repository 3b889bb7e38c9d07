"""What every bus process shares: settings, the zenoh config, the service skeleton, the router."""

from services.runtime.bus import Inbox, Latched, LatchedInbox, Outbox
from services.runtime.service import (
    RequestError,
    ServiceBase,
    StopRequested,
    install_stop_signals,
    request,
)
from services.runtime.settings import ServiceSettings, SettingsError, service_config
from services.runtime.worker import Counters, Worker
from services.runtime.zconfig import ZenohConfigError, build_config, config_from_settings

__all__ = [
    "Counters",
    "Inbox",
    "Latched",
    "LatchedInbox",
    "Outbox",
    "RequestError",
    "ServiceBase",
    "ServiceSettings",
    "StopRequested",
    "SettingsError",
    "Worker",
    "ZenohConfigError",
    "build_config",
    "config_from_settings",
    "install_stop_signals",
    "request",
    "service_config",
]
