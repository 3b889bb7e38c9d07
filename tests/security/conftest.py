"""Fixtures of the security tests: the system tests' trained elbow1 model, shared."""

from tests.system.conftest import elbow1_update  # noqa: F401  (a fixture, used by name)
