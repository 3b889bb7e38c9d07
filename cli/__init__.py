"""The ``rmae`` command line: one sub-command group per area of the project."""
