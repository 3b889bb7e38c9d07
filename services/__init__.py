"""One package per bus process; bus holds what every process shares."""
