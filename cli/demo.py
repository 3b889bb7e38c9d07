"""``rmae demo``: the whole system through the launcher, a rupture mid-run, a report in DIR."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext
from pathlib import Path
from typing import Annotated, Any

import typer

app = typer.Typer()
DEFAULT_OUT = Path("runs/demo")
# the emulated robot of --gateway ros2 is not the nominal twin: it has friction the geometric model
# lacks and noisy sensors, as hardware does (the system never sees these settings)
ROBOT_TWIN: dict[str, Any] = {
    "effects": [{"name": "joint_friction", "params": {"friction_nm": 0.1}}],
    "noise_theta_rad": 0.001,
    "noise_tension_n": 0.2,
    "noise_length_mm": 0.05,
}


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
        _ros2_robot(robot, lockstep, seed) if gateway == "ros2" else nullcontext({})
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


@contextmanager
def _ros2_robot(robot: str, lockstep: bool, seed: int) -> Iterator[dict[str, Any]]:
    """The robot of ``--gateway ros2``: a ROS 2 driver emulated over rmw_zenoh on its own router.

    The system runs compose's hw profile (the ``ros2`` backend, told the robot's router through
    RMAE_ROS2_ZENOH_CONNECT) and sees the robot only through its ROS topics; the planned rupture
    is made inside the emulator's twin, so the system must find it in the data.
    """
    import zenoh

    from bus.router import free_tcp_endpoint, router
    from hw_gateway.ros2.emulator import EmulatorSettings, RobotEmulator
    from hw_gateway.ros2.node import zenoh_config
    from schemas.messages import Reply, SimRuptureRequest
    from schemas.robots import load_robot

    endpoint = free_tcp_endpoint()
    settings = EmulatorSettings(robot=robot, twin="sim", twin_fields={"seed": seed, **ROBOT_TWIN},
                                lockstep=lockstep, zenoh_connect=[endpoint])  # fmt: skip
    with router([endpoint]), zenoh.open(zenoh_config("client", [endpoint])) as session:
        emu = RobotEmulator(settings, load_robot(robot), session).start()

        def inject(req: SimRuptureRequest) -> Reply:
            emu.inject_rupture(req.muscle, req.kind, req.offset_mm)
            return Reply(ok=True, detail={"injected_by": "ros2 robot emulator"})

        try:
            yield {"profile": "hw", "env": {"RMAE_ROS2_ZENOH_CONNECT": endpoint}, "inject": inject}
        finally:
            emu.stop()
