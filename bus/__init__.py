"""What every bus process shares: settings, the zenoh config, the service skeleton, the router."""

from bus.endpoints import Inbox, Latched, LatchedInbox, Outbox
from bus.service import (
    RequestError,
    ServiceBase,
    StopRequested,
    install_stop_signals,
    request,
)
from bus.settings import ServiceSettings, SettingsError, service_config
from bus.worker import Counters, Worker
from bus.zconfig import ZenohConfigError, build_config, config_from_settings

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
