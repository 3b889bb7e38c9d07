"""``rmae chaos``: faults, hostile input and load on the running system; chaos.json, report.md."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer()


@app.command("chaos")
def chaos(
    out: Annotated[Path, typer.Option("--out", help="folder for chaos.json, report.md, kills.png")],
    robot: Annotated[str, typer.Option("--robot", help="elbow1 or arm5")] = "elbow1",
    quick: Annotated[
        bool,
        typer.Option(
            "--quick",
            help="one kill per process, 10^3 payloads per key, 5 store crashes, no load run",
        ),
    ] = False,
    load_min: Annotated[
        float | None,
        typer.Option(help="minutes of the real-time run beside a CPU hog (default 10; quick 0)"),
    ] = None,
    fuzz_n: Annotated[
        int | None, typer.Option(help="payloads per key and identity (default 10^5; quick 10^3)")
    ] = None,
    store_trials: Annotated[
        int | None, typer.Option(help="model-store crashes mid-write (default 200; quick 5)")
    ] = None,
    kill: Annotated[
        list[str] | None,
        typer.Option(
            "--kill",
            help="processes to kill (repeatable): router, gateway, model_store, learner, "
            "controller, estimator, detector, verifier (default: all)",
        ),
    ] = None,
    part: Annotated[
        list[str] | None,
        typer.Option(
            "--part",
            help="parts to run (repeatable): store, kills, intruder, fuzz, hostile, load "
            "(default: all)",
        ),
    ] = None,
    fuzz_key: Annotated[
        list[str] | None,
        typer.Option(
            "--fuzz-key",
            help="keys to fuzz (repeatable; default: all): sensors, command, ..., "
            "gateway/authority, model_store/latest, ... (see chaos.json)",
        ),
    ] = None,
    resume: Annotated[
        bool,
        typer.Option(
            "--resume",
            help="fuzz only the keys that DIR/chaos.json has not finished (same robot, seed, "
            "--fuzz-n)",
        ),
    ] = False,
    seed: Annotated[int, typer.Option(help="seeds targets, payloads and crash moments")] = 0,
) -> None:
    """SIGKILL every process at three moments, crash the model-store mid-write, fuzz every key,
    send hostile commands, and run under load; every figure against its target."""
    from experiments.chaos.run import ChaosFailedError, ChaosOptionError, run_chaos
    from schemas.robots import available_robots

    if robot not in available_robots():
        raise typer.BadParameter(f"{robot!r}: shipped robots are {available_robots()}")
    for name, value in (("--load-min", load_min), ("--fuzz-n", fuzz_n),
                        ("--store-trials", store_trials)):  # fmt: skip
        if value is not None and value < 0:
            raise typer.BadParameter("must be ≥ 0", param_hint=name)
    try:
        run_chaos(
            robot, out, quick=quick, seed=seed, load_min=load_min, fuzz_n=fuzz_n,
            store_trials=store_trials, targets=tuple(kill) if kill else None,
            parts=tuple(part) if part else None, fuzz_keys=tuple(fuzz_key) if fuzz_key else None,
            resume=resume,
        )  # fmt: skip
    except ChaosOptionError as exc:
        raise typer.BadParameter(str(exc), param_hint=exc.option) from None
    except ChaosFailedError as exc:
        typer.echo(f"chaos failed: {exc}", err=True)
        raise typer.Exit(1) from None
