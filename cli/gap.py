"""``rmae gap``: record measured data with hidden effects, and find what the nominal twin misses."""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from cli.sim import RobotOpt, _effects

app = typer.Typer(help="Sim-vs-measured gap: record excitation data, find the missing effects.")


def progress_to_stderr() -> None:
    """The search's round-by-round progress (minutes on arm5) on stderr; stdout keeps the JSON."""
    gap_log = logging.getLogger("sim_plant.gap")
    if not gap_log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("gap find: %(message)s"))
        gap_log.addHandler(handler)
        gap_log.setLevel(logging.INFO)


def _spec(robot: str) -> Any:
    from cli.robots import robot_spec

    return robot_spec(robot)


def _names(values: list[str], option: str) -> tuple[str, ...]:
    """Effect names given to ``option``, each checked against the registry."""
    from sim_plant.effects import REGISTRY

    names = tuple(n.strip() for v in values for n in v.split(",") if n.strip())
    unknown = [n for n in names if n not in REGISTRY]
    if unknown or not names:
        msg = f"unknown effects {unknown}; known: {sorted(REGISTRY)}"
        raise typer.BadParameter(msg, param_hint=option)
    return names


@app.command()
def record(
    robot: RobotOpt,
    out: Annotated[Path, typer.Option("--out", help="MCAP file to write")],
    effect: Annotated[
        list[str] | None,
        typer.Option("--effect", help="hidden effect NAME[:PARAM=VALUE,...] (repeatable)"),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="excitation program and noise seed")] = 0,
    no_temperature: Annotated[
        bool,
        typer.Option("--no-temperature", help="leave out the temperature channel (no sensor)"),
    ] = False,
    program: Annotated[
        str | None,
        typer.Option("--program", help="separate:A,B = excitation that tells effects A, B apart"),
    ] = None,
) -> None:
    """Drive the twin (with hidden effects, always with sensor noise) through the excitation
    program and record sensor frames, commands and the session's temperature (the elastic
    elements warm up 25 -> ~40 degC over a recording)."""
    from sim_plant.gap.data import write_measured
    from sim_plant.gap.record import record as run_record

    spec = _spec(robot)
    effects = _effects(effect or [], spec)
    if seed < 0:
        raise typer.BadParameter("seed must be >= 0", param_hint="--seed")
    config = None
    if program is not None:
        from sim_plant.gap.excitation import separating_config

        kind, _, names = program.partition(":")
        pair = _names([names], "--program") if kind == "separate" else ()
        if len(pair) != 2:
            raise typer.BadParameter(
                "expected separate:A,B (two effect names)", param_hint="--program"
            )
        from sim_plant.gap.library import separating_program, separation

        if separating_program(*pair) is None:
            why = f"no recording of this kind separates {pair[0]} and {pair[1]}"
            raise typer.BadParameter(f"{why}: {separation(*pair)}", param_hint="--program")
        config = separating_config(*pair)
    m = run_record(spec, effects, seed, config=config)
    if program is not None:
        m.meta["program"] = program
    if no_temperature:
        m.temperature_c = None
    write_measured(out, spec, m)
    typer.echo(json.dumps({"out": str(out), "frames": m.n_frames, "trajectories": len(m.starts)}))


@app.command()
def find(
    robot: RobotOpt,
    measured: Annotated[
        list[Path],
        typer.Option(
            "--measured",
            help="MCAP recording to explain; repeat it for several recordings of the robot: each "
            "is explained in OUT/<n>-<name>/, and OUT/agreement.md says which effects they all "
            "take and which are uncertain",
        ),
    ],
    out: Annotated[Path, typer.Option("--out", help="directory for report.json/model.json/.md")],
    candidates: Annotated[
        str | None,
        typer.Option("--candidates", help="comma-separated effect names to try (default: all)"),
    ] = None,
    exclude: Annotated[
        list[str] | None,
        typer.Option("--exclude", help="effect name left out of the candidates (repeatable)"),
    ] = None,
    rmae_check: Annotated[
        bool, typer.Option("--rmae-check", help="also compare RMAE trained from both twins")
    ] = False,
    floor: Annotated[
        float | None,
        typer.Option(
            "--floor",
            help="held-out chi2/N the verdict accepts as the noise (default: the "
            "recording's own from its sigma estimate, at most 1.1); loosen it for noise "
            "that is not white",
        ),  # fmt: skip
    ] = None,
) -> None:
    """Replay the measured commands through the nominal twin, name the missing effects, fit them
    and write the report and the corrected model."""
    from sim_plant.gap.data import read_measured
    from sim_plant.gap.find import find as run_find
    from sim_plant.gap.select import Rules
    from sim_plant.gap.stats import GapDataError

    if floor is not None and not floor >= 1.0:  # below 1 asks for less than the noise itself
        raise typer.BadParameter(f"{floor}: the floor is a chi2/N >= 1", param_hint="--floor")
    rules = Rules() if floor is None else Rules(verdict_floor=floor, floor_from_noise=False)

    spec = _spec(robot)
    only = None if candidates is None else _names([candidates], "--candidates")
    skip = () if not exclude else _names(exclude, "--exclude")
    for f in measured:
        if not f.is_file():
            raise typer.BadParameter(f"{f}: no such file", param_hint="--measured")
    several = len(measured) > 1
    dirs = [out / f"{i + 1}-{f.stem}" for i, f in enumerate(measured)] if several else [out]
    progress_to_stderr()
    recordings = []
    for f in measured:  # every recording is read (and refused) before a long search runs
        try:
            recordings.append(read_measured(f, spec))
        except GapDataError as exc:
            raise typer.BadParameter(f"{f}: {exc}", param_hint="--measured") from None
    docs = []
    for f, m, d in zip(measured, recordings, dirs, strict=True):
        try:
            docs.append(run_find(spec, m, d, rules=rules, only=only, exclude=skip,
                                 rmae_check=rmae_check))  # fmt: skip
        except GapDataError as exc:
            raise typer.BadParameter(f"{f}: {exc}", param_hint="--measured") from None
    keys = ("verdict", "verdict_floor", "effects", "partial", "held_out_gap_before",
            "held_out_gap_after", "look_alikes", "not_tried", "seconds", "rmae_check")  # fmt: skip
    summaries = []
    for doc in docs:
        summary = {k: doc[k] for k in keys if k in doc}
        summary["remaining"] = doc["remaining"]["line"]
        summaries.append(summary)
    if not several:
        typer.echo(json.dumps(summaries[0], indent=1))
        return
    from sim_plant.gap import agree

    doc = agree.agreement(docs, [d.name for d in dirs])
    agree.write(out, doc)
    typer.echo(json.dumps({"verdict": doc["verdict"], "verdicts": doc["verdicts"],
                           "uncertain": doc["uncertain"], "out": str(out / "agreement.md")},
                          indent=1))  # fmt: skip


@app.command("agree")
def agree_cmd(
    finds: Annotated[
        list[Path], typer.Argument(help="directories of earlier finds (or their report.json)")
    ],
    out: Annotated[Path, typer.Option("--out", help="directory for agreement.json/.md")],
) -> None:
    """Compare finds run on several recordings of one robot: which effects all of them take,
    which only some (uncertain), and whether their values agree within their intervals."""
    from sim_plant.gap import agree
    from sim_plant.gap.stats import GapDataError

    try:
        docs, names = agree.read_reports(list(finds))
        doc = agree.agreement(docs, names)
    except GapDataError as exc:
        raise typer.BadParameter(str(exc), param_hint="FINDS") from None
    agree.write(out, doc)
    typer.echo(agree.markdown(doc))
