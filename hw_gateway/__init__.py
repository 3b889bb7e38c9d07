"""The gateway process: one Plant contract and its backends, safety limits, watchdog, authority."""
