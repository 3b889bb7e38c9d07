"""The bus runtime every process shares: settings, the zenoh config, typed endpoints, the
service skeleton and the one core/shell contract (``ServiceCore`` + ``CoreService``), the router."""

from bus.core import ServiceCore
from bus.endpoints import Inbox, Latched, LatchedInbox, Outbox
from bus.service import (
    RequestError,
    ServiceBase,
    StopRequested,
    install_stop_signals,
    request,
)
from bus.settings import ServiceSettings, SettingsError, service_config
from bus.shell import CoreService
from bus.worker import Counters, Worker
from bus.zconfig import ZenohConfigError, build_config, config_from_settings

__all__ = [
    "CoreService",
    "Counters",
    "Inbox",
    "Latched",
    "LatchedInbox",
    "Outbox",
    "RequestError",
    "ServiceBase",
    "ServiceCore",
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
