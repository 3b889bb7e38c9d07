"""``rmae serve NAME``: run one bus process in the foreground (same as ``python -m <module>``)."""

from __future__ import annotations

import importlib
from typing import Annotated

import typer

app = typer.Typer(help="Run one bus process (settings from RMAE_* environment variables).")

MODULES = {
    "gateway": "hw_gateway.service",
    "learner": "services.learner.service",
    "controller": "services.controller.service",
    "estimator": "services.estimator.service",
    "detector": "services.detector.service",
    "verifier": "services.verifier.service",
    "model-store": "services.model_store.service",
    "model_store": "services.model_store.service",
}


@app.command("serve")
def serve(name: Annotated[str, typer.Argument(help="gateway, learner, controller, ...")]) -> None:
    """Run service NAME until SIGTERM/SIGINT."""
    module = MODULES.get(name)
    if module is None:
        raise typer.BadParameter(f"unknown service {name!r}; services: {sorted(MODULES)}")
    raise typer.Exit(importlib.import_module(module).main())
