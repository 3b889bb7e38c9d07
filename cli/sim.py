"""``rmae sim``: inspect, run, render and time the MuJoCo twins."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

app = typer.Typer(help="MuJoCo twins: describe, run and record, render, benchmark.")

RobotOpt = Annotated[str, typer.Option("--robot", help="shipped robot name or a JSON file")]
_RUPTURE = re.compile(r"^(\d+):([ab])@([0-9.eE+-]+)(?::([0-9.eE+-]+))?$")


def _spec(robot: str) -> Any:
    from cli.robots import robot_spec

    return robot_spec(robot)


def _model(path: Path, robot: str) -> tuple[Any, list[Any]]:
    """The description and effects of a twin model file; it must be for ``robot``."""
    from sim_plant.gap.model_file import ModelFileError, load_model

    try:
        spec, effects = load_model(path)
    except ModelFileError as exc:
        raise typer.BadParameter(str(exc), param_hint="--model") from None
    if spec.name != robot:
        raise typer.BadParameter(
            f"{path} describes robot {spec.name!r}, not {robot!r}", param_hint="--model"
        )
    return spec, effects


def _print_json(data: Any) -> None:
    typer.echo(json.dumps(data, indent=1))


@app.command()
def info(robot: RobotOpt) -> None:
    """Print the RobotSpec as JSON."""
    typer.echo(_spec(robot).model_dump_json(indent=1))


@app.command()
def effects() -> None:
    """Print the effect registry (name, what it models, parameters with unit/default/range)."""
    from sim_plant.effects import registry_as_dict

    _print_json(registry_as_dict())


def _effects(args: list[str], spec: Any) -> list[Any]:
    from sim_plant.effects import EffectError, make_effect, parse_effect_arg

    out = []
    for arg in args:
        try:
            name, params = parse_effect_arg(arg)
            e = make_effect(name, **params)
            e.check(spec)
        except EffectError as exc:
            raise typer.BadParameter(str(exc), param_hint="--effect") from None
        out.append(e)
    return out


def _ruptures(args: list[str], spec: Any, duration_s: float) -> list[Any]:
    from sim_plant.runner import RuptureEvent

    out, seen = [], set()
    for arg in args:
        m = _RUPTURE.match(arg.strip())
        if not m:
            raise typer.BadParameter(
                f"{arg!r}: expected MUSCLE:a|b@T_S[:OFFSET_MM]", param_hint="--rupture"
            )
        number, kind, t_s, off = int(m[1]), m[2], float(m[3]), m[4]
        if number not in spec.rupturable:
            msg = f"{arg!r}: muscle #{number} is not rupturable (rupturable: {spec.rupturable})"
            raise typer.BadParameter(msg, param_hint="--rupture")
        if not 0.0 <= t_s < duration_s or number in seen:
            msg = f"{arg!r}: time must be in [0, duration) and each muscle break once"
            raise typer.BadParameter(msg, param_hint="--rupture")
        if (kind == "b") != (off is not None) or (off is not None and float(off) == 0.0):
            msg = f"{arg!r}: kind b needs a non-zero :OFFSET_MM, kind a takes none"
            raise typer.BadParameter(msg, param_hint="--rupture")
        seen.add(number)
        out.append(RuptureEvent(number, kind, t_s, float(off or 0.0)))  # type: ignore[arg-type]
    return out


def _targets(arg: str, spec: Any, seed: int, n: int) -> np.ndarray:
    from sim_plant.runner import random_targets

    if arg == "random":
        return random_targets(spec, n, np.random.default_rng(seed))
    try:
        data = np.asarray(json.loads(Path(arg).read_text()), dtype=float)
    except (OSError, ValueError) as exc:
        msg = f"{arg!r}: not 'random' nor a JSON file ({exc})"
        raise typer.BadParameter(msg, param_hint="--targets") from None
    data = data.reshape(-1, spec.D) if data.ndim == 1 else data
    lo, hi = np.array(spec.joint_ranges_rad()).T
    if data.ndim != 2 or data.shape[1] != spec.D or len(data) == 0:
        raise typer.BadParameter(
            f"{arg!r}: expected a list of {spec.D}-angle postures", param_hint="--targets"
        )
    if not np.all(np.isfinite(data)) or np.any(data < lo) or np.any(data > hi):
        raise typer.BadParameter(
            f"{arg!r}: postures must lie in the joint ranges", param_hint="--targets"
        )
    return data


def _noise(arg: str | None) -> Any:
    from sim_plant.plant import NoiseSpec

    if arg is None:
        return None
    try:
        theta, tension, length = (float(x) for x in arg.split(","))
        return NoiseSpec(theta_rad=theta, tension_n=tension, length_mm=length)
    except ValueError:
        msg = f"{arg!r}: expected three sigmas >= 0: THETA_RAD,TENSION_N,LENGTH_MM"
        raise typer.BadParameter(msg, param_hint="--noise") from None


@app.command()
def run(
    robot: RobotOpt,
    duration: Annotated[float, typer.Option("--duration", help="plant seconds", min=0.01)],
    out: Annotated[Path, typer.Option("--out", help="MCAP file to write")],
    seed: Annotated[int, typer.Option("--seed")] = 0,
    effect: Annotated[
        list[str] | None, typer.Option("--effect", help="NAME:PARAM=VALUE,...")
    ] = None,
    rupture: Annotated[
        list[str] | None, typer.Option("--rupture", help="MUSCLE:a|b@T_S[:OFFSET_MM]")
    ] = None,
    targets: Annotated[
        str, typer.Option("--targets", help="'random' or a JSON file of postures [rad]")
    ] = "random",
    hold_s: Annotated[float, typer.Option("--hold-s", help="seconds per target", min=0.05)] = 2.0,
    noise: Annotated[
        str | None,
        typer.Option("--noise", help="sensor noise sigmas THETA_RAD,TENSION_N,LENGTH_MM"),
    ] = None,
    model: Annotated[
        Path | None,
        typer.Option("--model", help="twin model JSON (e.g. a gap find's model.json)"),
    ] = None,
) -> None:
    """Run the twin through held postures and record sensors and commands to MCAP.

    Length commands come from the wrapped-route statics of the nominal twin (no RMAE), ramped
    over 0.5 s to each target; effects change only the twin.
    """
    from sim_plant.runner import run_recording

    spec, base_effects = _model(model, robot) if model is not None else (_spec(robot), [])
    effs = base_effects + _effects(effect or [], spec)
    events = _ruptures(rupture or [], spec, duration)
    n_targets = max(1, int(np.ceil(duration / hold_s)))
    postures = _targets(targets, spec, seed, n_targets)
    sigma = _noise(noise)
    summary = run_recording(
        spec,
        postures,
        duration_s=duration,
        out=out,
        hold_s=hold_s,
        effects=effs,
        ruptures=events,
        noise=sigma,
        seed=seed,
    )
    _print_json(summary.__dict__)


@app.command()
def render(
    robot: RobotOpt,
    theta_deg: Annotated[str, typer.Option("--theta-deg", help="joint angles A,B,... [deg]")],
    out: Annotated[Path, typer.Option("--out", help="PNG file to write")],
) -> None:
    """Write a PNG of the twin in a posture."""
    from sim_plant.render import RenderError, render_png

    spec = _spec(robot)
    try:
        theta = np.radians([float(x) for x in theta_deg.split(",")])
    except ValueError:
        raise typer.BadParameter(
            f"{theta_deg!r}: comma-separated degrees", param_hint="--theta-deg"
        ) from None
    lo, hi = np.array(spec.joint_ranges_rad()).T
    if theta.shape != (spec.D,) or np.any(theta < lo - 1e-9) or np.any(theta > hi + 1e-9):
        ranges = ", ".join(
            f"{np.degrees(a):.0f}..{np.degrees(b):.0f}" for a, b in zip(lo, hi, strict=True)
        )
        msg = f"{theta_deg!r}: need {spec.D} angles within [{ranges}] deg"
        raise typer.BadParameter(msg, param_hint="--theta-deg")
    try:
        typer.echo(str(render_png(spec, theta, out)))
    except RenderError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(1) from None


@app.command()
def bench(
    robot: RobotOpt,
    seconds: Annotated[
        float, typer.Option("--seconds", help="plant seconds per run", min=0.1)
    ] = 5.0,
    repeats: Annotated[int, typer.Option("--repeats", min=1)] = 3,
) -> None:
    """Print steps per second and the real-time factor as JSON."""
    from sim_plant.bench import bench as run_bench

    _print_json(run_bench(_spec(robot), sim_s=seconds, repeats=repeats).as_dict())
