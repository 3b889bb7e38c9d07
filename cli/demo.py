"""``rmae demo``: the whole system through the launcher, a rupture mid-run, a report in DIR."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer()
DEFAULT_OUT = Path("runs/demo")


@app.command("demo")
def demo(
    robot: Annotated[str, typer.Option(help="elbow1 or arm5")] = "elbow1",
    rupture: Annotated[str, typer.Option(help="MUSCLE:a|b[@T_S][:OFFSET_MM], T_S plant s")] = "2:a",
    lockstep: Annotated[bool, typer.Option("--lockstep/--realtime", help="lock-step time")] = True,
    out: Annotated[Path, typer.Option("--out", help="output folder")] = DEFAULT_OUT,
    seed: Annotated[int, typer.Option(help="seeds the targets")] = 0,
    learn_s: Annotated[float, typer.Option(help="least plant time of learning motion")] = 40.0,
    relearn_s: Annotated[float, typer.Option(help="plant time of relearning")] = 30.0,
) -> None:
    """Initial training, online learning, a rupture, detection, verification, relearning."""
    from schemas.robots import load_robot
    from services.scenario.plan import RuptureSpec, RuptureSpecError
    from services.scenario.run import ScenarioFailedError, run_demo

    try:
        RuptureSpec.parse(rupture, load_robot(robot))
    except (RuptureSpecError, KeyError) as exc:
        raise typer.BadParameter(str(exc)) from None
    try:
        run_demo(
            robot,
            rupture,
            lockstep,
            out,
            seed=seed,
            plan_kw={"learn_s": learn_s, "relearn_s": relearn_s},
        )
    except ScenarioFailedError as exc:
        typer.echo(f"demo failed: {exc}", err=True)
        raise typer.Exit(1) from None
