"""``rmae scenario run``: drive a scenario on a running system (``rmae up`` or compose)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(help="Scenarios on a running system.", no_args_is_help=True)


@app.command("run")
def run(
    robot: Annotated[str, typer.Option(help="robot on the bus")] = "elbow1",
    connect: Annotated[str, typer.Option(help="router endpoint")] = "tcp/127.0.0.1:7447",
    rupture: Annotated[
        str | None, typer.Option(help="MUSCLE:a|b[@T_S][:OFFSET_MM] (sim gateway)")
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="write summary.json and report.md here")
    ] = None,
    seed: Annotated[int, typer.Option()] = 0,
    learn_s: Annotated[float, typer.Option()] = 40.0,
    relearn_s: Annotated[float, typer.Option(help="plant time of relearning")] = 120.0,
) -> None:
    """Random motion for learning, evaluation, optional rupture, evaluation, relearning."""
    from experiments.harness.driver import ScenarioSettings
    from experiments.harness.plan import RuptureSpec, RuptureSpecError, build_plan
    from experiments.harness.run import ScenarioFailedError, run_scenario
    from schemas.robots import load_robot

    spec = load_robot(robot)
    try:
        rup = RuptureSpec.parse(rupture, spec) if rupture else None
    except RuptureSpecError as exc:
        raise typer.BadParameter(str(exc)) from None
    plan = build_plan(spec, rup, seed=seed, learn_s=learn_s, relearn_s=relearn_s)
    settings = ScenarioSettings(robot=robot, zenoh_connect=[connect])
    try:
        run_scenario(settings, plan, out)
    except (ScenarioFailedError, TimeoutError) as exc:
        typer.echo(f"scenario failed: {exc}", err=True)
        raise typer.Exit(1) from None
