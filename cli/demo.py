"""``rmae demo``: the whole system through the launcher, a rupture mid-run, a report in DIR."""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Annotated, Any

import typer

app = typer.Typer()
DEFAULT_OUT = Path("runs/demo")


@app.command("demo")
def demo(
    robot: Annotated[str, typer.Option(help="elbow1 or arm5")] = "elbow1",
    rupture: Annotated[
        str,
        typer.Option(
            help="MUSCLE:a|b|motor_off\\[@T_S|@ready]\\[:OFFSET_MM]; without @: a seeded random "
            "moment of the learning, often before the detector's model is ready"
        ),
    ] = "2:a",
    lockstep: Annotated[bool, typer.Option("--lockstep/--realtime", help="lock-step time")] = True,
    out: Annotated[Path, typer.Option("--out", help="output folder")] = DEFAULT_OUT,
    seed: Annotated[int, typer.Option(help="seeds the targets")] = 0,
    learn_s: Annotated[float, typer.Option(help="least plant time of learning motion")] = 40.0,
    relearn_s: Annotated[float, typer.Option(help="plant time of relearning")] = 120.0,
    gateway: Annotated[
        str, typer.Option(help="sim: the MuJoCo twin; ros2: an emulated ROS 2 robot (rmw_zenoh)")
    ] = "sim",
    verify: Annotated[
        str,
        typer.Option(
            help="on: the system as built; off: r is never sent and nothing acts on an alarm "
            "(learning goes on without r, as the paper's run without verification)"
        ),
    ] = "on",
) -> None:
    """Initial training, online learning, a rupture, detection, verification, relearning."""
    from experiments.harness.emulated import emulated_robot
    from experiments.harness.plan import RuptureSpec, RuptureSpecError
    from experiments.harness.run import ScenarioFailedError, run_demo
    from schemas.robots import load_robot

    try:
        RuptureSpec.parse(rupture, load_robot(robot))
    except (RuptureSpecError, KeyError) as exc:
        raise typer.BadParameter(str(exc)) from None
    if verify not in ("on", "off"):
        raise typer.BadParameter(f"{verify!r} is not on or off", param_hint="--verify")
    if gateway not in ("sim", "ros2"):
        raise typer.BadParameter(f"{gateway!r} is not sim or ros2", param_hint="--gateway")
    robot_side: AbstractContextManager[dict[str, Any]] = (
        emulated_robot(robot, lockstep, seed) if gateway == "ros2" else nullcontext({})
    )
    try:
        with robot_side as hw:
            run_demo(
                robot,
                rupture,
                lockstep,
                out,
                seed=seed,
                plan_kw={"learn_s": learn_s, "relearn_s": relearn_s},
                verify=verify == "on",
                **hw,
            )
    except ScenarioFailedError as exc:
        typer.echo(f"demo failed: {exc}", err=True)
        raise typer.Exit(1) from None
