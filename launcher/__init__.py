"""Runs the services compose.yaml declares as local processes, with a Python zenoh router."""
