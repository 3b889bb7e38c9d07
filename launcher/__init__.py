"""Runs the services compose.yaml declares as local processes, with a Python zenoh router."""

from launcher.compose import ComposeError, ServiceDef
from launcher.core import Launcher, ServiceDiedError

__all__ = ["ComposeError", "Launcher", "ServiceDef", "ServiceDiedError"]
