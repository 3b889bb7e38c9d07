"""``rmae experiment``: the paper's experiments reproduced in-process on the twins."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(help="Reproduce the paper's experiments in-process (lock-step, twins).")


@app.command()
def elbow1(
    out: Annotated[Path, typer.Option("--out", help="folder for results.json, report.md, PNGs")],
    seeds: Annotated[int, typer.Option("--seeds", min=1, help="number of seeds")] = 5,
    quick: Annotated[
        bool, typer.Option("--quick", help="shorter runs: 60 s of online learning, 3 targets")
    ] = False,
    jobs: Annotated[int, typer.Option("--jobs", min=1, help="seeds run in parallel")] = 2,
    tension_floor: Annotated[
        str,
        typer.Option(
            "--tension-floor",
            help="the controller's tension term: zero (the paper's w1‖f‖) or bias (w1‖f − f_bias‖)",
        ),
    ] = "zero",
    tension_bound: Annotated[
        str,
        typer.Option(
            "--tension-bound",
            help="none (the paper's L_control) or bias: no planned tension under f_bias, "
            "the least stiffness control holds (a one-sided term, w1‖f‖ kept)",
        ),
    ] = "none",
    rupture_hold_mm: Annotated[
        float | None,
        typer.Option(
            "--rupture-hold-mm",
            help="ruptured #2's length reading [mm] (default: its value at the rupture)",
        ),
    ] = None,
    rupture_wind: Annotated[
        bool,
        typer.Option(
            "--rupture-wind",
            help="no held reading: ruptured #2's motor winds the slack wire to its over-wind "
            "stop (l_ref − 100 mm), as the plant does by itself",
        ),
    ] = False,
    anchor: Annotated[
        str,
        typer.Option(
            "--anchor",
            help="extra row of every online update: zero (the paper's (0,0,0)), none, or "
            "calibration (elbow1's calibration state: nominal posture, f = 0)",
        ),
    ] = "calibration",
    empty_store_without_r: Annotated[
        bool,
        typer.Option(
            "--empty-store-without-r",
            help="learning without r starts from an empty store (default: it keeps the intact "
            "run's samples, as a system that never verified the rupture would)",
        ),
    ] = False,
    a_prime_start: Annotated[
        str,
        typer.Option(
            "--a-prime-start",
            help="where A' starts its z-search: substituted (method A's substitution of the "
            "cut muscle's f and l, as the estimator service does) or reading (the paper's)",
        ),
    ] = "substituted",
    f_bias_n: Annotated[
        float | None,
        typer.Option(
            "--f-bias-n",
            help="the stiffness control's bias tension [N] (default: elbow1's 15 N); the "
            "encoders are re-zeroed under it",
        ),
    ] = None,
    online_lr: Annotated[
        float | None,
        typer.Option(
            "--online-lr",
            help="Adam's step size in the online updates (default: rmae's 1e-3; the paper gives "
            "none)",
        ),
    ] = None,
) -> None:
    """The 1-DOF protocol: both tables of the paper, detection and verification."""
    from dataclasses import replace

    from experiments.elbow1 import Config, with_bias_tension
    from experiments.run import run_elbow1
    from rmae.errors import RmaeInputError
    from rmae.params import A_PRIME_STARTS, ANCHORS, TENSION_BOUNDS, TENSION_FLOORS
    from schemas.robots import load_robot

    if tension_floor not in TENSION_FLOORS:
        raise typer.BadParameter(" or ".join(TENSION_FLOORS), param_hint="--tension-floor")
    if tension_bound not in TENSION_BOUNDS:
        raise typer.BadParameter(" or ".join(TENSION_BOUNDS), param_hint="--tension-bound")
    if rupture_wind and rupture_hold_mm is not None:
        raise typer.BadParameter(
            "a wound wire's reading follows its command; leave out --rupture-hold-mm",
            param_hint="--rupture-wind",
        )
    if anchor not in ANCHORS:
        raise typer.BadParameter(" or ".join(ANCHORS), param_hint="--anchor")
    if a_prime_start not in A_PRIME_STARTS:
        raise typer.BadParameter(" or ".join(A_PRIME_STARTS), param_hint="--a-prime-start")
    base = Config.quick() if quick else Config()
    try:
        online = base.online if online_lr is None else replace(base.online, lr=online_lr)
    except RmaeInputError as e:
        raise typer.BadParameter(str(e), param_hint="--online-lr") from e
    if f_bias_n is not None:
        try:
            with_bias_tension(load_robot("elbow1"), f_bias_n)
        except ValueError as e:
            raise typer.BadParameter(str(e), param_hint="--f-bias-n") from e
    cfg = replace(
        base,
        online=online,
        control=replace(base.control, tension_floor=tension_floor, tension_bound=tension_bound),
        estimate=replace(base.estimate, a_prime_start=a_prime_start),
        anchor=anchor,
        rupture_hold_mm=rupture_hold_mm,
        rupture_wind=rupture_wind,
        without_r_keeps_store=not empty_store_without_r,
        f_bias_n=f_bias_n,
    )
    res = run_elbow1(
        out,
        cfg,
        seeds,
        jobs,
        progress=lambda k, n: typer.echo(f"seed {k}/{n} done", err=True),
    )
    typer.echo((out / "report.md").read_text())
    typer.echo(f"wrote {out / 'results.json'} in {res['elapsed_s']:.0f} s")


@app.command()
def arm5(
    out: Annotated[Path, typer.Option("--out", help="folder for results.json, report.md, PNGs")],
    seeds: Annotated[int, typer.Option("--seeds", min=1, help="number of seeds")] = 5,
    quick: Annotated[
        bool,
        typer.Option(
            "--quick",
            help="shorter runs: 40 s of online learning, 3 targets, two detection cases, no "
            "corrected-twin row",
        ),
    ] = False,
    jobs: Annotated[int, typer.Option("--jobs", min=1, help="seed runs in parallel")] = 2,
    gap_model: Annotated[
        Path | None,
        typer.Option(
            "--gap-model",
            help="a `rmae gap find` output folder to take the corrected twin from (default: "
            "record the hidden effects and find it in this run)",
        ),
    ] = None,
    no_gap: Annotated[
        bool, typer.Option("--no-gap", help="leave out the corrected-twin row")
    ] = False,
    report_only: Annotated[
        bool,
        typer.Option(
            "--report-only",
            help="write the report from the seeds a run cut short left in OUT/partial/",
        ),
    ] = False,
) -> None:
    """The paper's arm tables and detection cases on the arm5 twin with hidden effects."""
    from experiments.arm5.run import GapModelError, report_from_partial, run_arm5
    from experiments.arm5.seed import Config

    cfg = Config.quick() if quick else Config()
    if report_only:
        try:
            report_from_partial(out, cfg)
        except FileNotFoundError as exc:
            raise typer.BadParameter(str(exc), param_hint="--out") from None
        typer.echo((out / "report.md").read_text())
        return
    corrected = not no_gap and (not quick or gap_model is not None)
    if corrected and gap_model is None:
        from cli.gap import progress_to_stderr

        progress_to_stderr()  # the gap find of the corrected twin takes minutes
    try:
        res = run_arm5(
            out, cfg, seeds, jobs, gap=gap_model, corrected=corrected,
            progress=lambda msg: typer.echo(msg, err=True),
        )  # fmt: skip
    except GapModelError as exc:
        raise typer.BadParameter(str(exc), param_hint="--gap-model") from None
    typer.echo((out / "report.md").read_text())
    typer.echo(f"wrote {out / 'results.json'} in {res['elapsed_s']:.0f} s")


@app.command()
def detection(
    out: Annotated[Path, typer.Option("--out", help="folder for detection.json, report.md, PNGs")],
    robot: Annotated[str, typer.Option(help="elbow1 or arm5")] = "elbow1",
    quick: Annotated[
        bool,
        typer.Option(
            "--quick",
            help="three cut times, the first two muscle/state pairs, 1 min intact, a 20-sample "
            "anomaly model",
        ),
    ] = False,
    lockstep: Annotated[bool, typer.Option("--lockstep/--realtime", help="lock-step time")] = True,
    intact_min: Annotated[
        float | None,
        typer.Option(help="minutes of intact motion counting false alarms (default 30; quick 1)"),
    ] = None,
    seed: Annotated[int, typer.Option(help="seeds the random targets")] = 0,
    when: Annotated[
        list[str] | None,
        typer.Option(
            "--when",
            help="cut times to run (repeatable): ready_1s, warmup, built, update, relearning, "
            "detector_restart, learner_restart (default: all; quick: the first three); "
            "settling (0.5 s after a repair) only when named",
        ),
    ] = None,
    cut: Annotated[
        list[str] | None,
        typer.Option(
            "--cut",
            help="muscle/state pairs to cut (repeatable), MUSCLE:a|b|motor_off (default: the "
            "robot's matrix; quick: its first two)",
        ),
    ] = None,
    intact_only: Annotated[
        bool, typer.Option("--intact-only", help="the intact period alone: a false-alarm run")
    ] = False,
    hidden_effects: Annotated[
        bool,
        typer.Option(
            "--hidden-effects",
            help="the robot behind the ROS 2 emulator, with joint friction and sensor noise the "
            "system is not told of (intact only)",
        ),
    ] = False,
    cpu_hog: Annotated[
        bool, typer.Option("--cpu-hog", help="one busy process per core for the whole run")
    ] = False,
) -> None:
    """The detection matrix on the running system: cuts at chosen moments, verdicts, repairs."""
    from experiments.detection.run import MATRIX, DetectionFailedError, run_detection

    if robot not in MATRIX:
        raise typer.BadParameter(f"{robot!r}: the matrix is defined for {sorted(MATRIX)}")
    if intact_min is not None and intact_min < 0:
        raise typer.BadParameter("must be ≥ 0", param_hint="--intact-min")
    try:
        run_detection(
            robot, out, quick=quick, lockstep=lockstep, seed=seed, intact_min=intact_min,
            whens=tuple(when) if when else None, cuts=tuple(cut) if cut else None,
            hidden_effects=hidden_effects, hog=cpu_hog, intact_only=intact_only,
        )  # fmt: skip
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from None
    except DetectionFailedError as exc:
        typer.echo(f"detection matrix failed: {exc}", err=True)
        raise typer.Exit(1) from None


@app.command()
def box(
    out: Annotated[Path, typer.Option("--out", help="folder for box.json, report.md, PNGs")],
    seeds: Annotated[int, typer.Option("--seeds", min=1, help="number of seeds")] = 5,
    verify: Annotated[
        str,
        typer.Option(
            "--verify",
            help="on, off or both: with verification (the system as built), without it (r never "
            "sent, nothing acts on an alarm), or each seed both ways",
        ),
    ] = "both",
    quick: Annotated[
        bool, typer.Option("--quick", help="15 s of intact learning, 30 s after the cut")
    ] = False,
) -> None:
    """The box task on the running system on arm5: #9 cut, relearning, the task again."""
    from experiments.box.run import BoxFailedError, run_box

    arms = {"on": (True,), "off": (False,), "both": (True, False)}
    if verify not in arms:
        raise typer.BadParameter(f"{verify!r} is not on, off or both", param_hint="--verify")
    try:
        doc = run_box(out, seeds, arms[verify], quick=quick, echo=typer.echo)
    except BoxFailedError as exc:
        typer.echo(f"box task failed: {exc}", err=True)
        raise typer.Exit(1) from None
    for arm, s in doc["summary"].items():
        typer.echo(f"{arm}: {s['success']} of {s['runs']} succeeded after the cut")
    typer.echo(f"wrote {out / 'box.json'} and {out / 'report.md'}")
