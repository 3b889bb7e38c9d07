"""One package per bus process; services.runtime holds what every process shares."""
