"""``rmae serve NAME``: run one bus process in the foreground (same as ``python -m <module>``)."""

from __future__ import annotations

import runpy
from typing import Annotated

import typer

app = typer.Typer(help="Run one bus process (settings from RMAE_* environment variables).")

MODULES = {
    "gateway": "hw_gateway",
    "learner": "services.learner",
    "controller": "services.controller",
    "estimator": "services.estimator",
    "detector": "services.detector",
    "verifier": "services.verifier",
    "model-store": "services.model_store",
    "model_store": "services.model_store",
}


@app.command("serve")
def serve(name: Annotated[str, typer.Argument(help="gateway, learner, controller, ...")]) -> None:
    """Run service NAME until SIGTERM/SIGINT."""
    module = MODULES.get(name)
    if module is None:
        raise typer.BadParameter(f"unknown service {name!r}; services: {sorted(MODULES)}")
    runpy.run_module(module, run_name="__main__", alter_sys=True)  # exits with its code
