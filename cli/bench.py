"""``rmae bench``: measure the core, the twins and the bus; print the table, write bench.json."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(no_args_is_help=False)


def _robots(text: str) -> tuple[str, ...]:
    from schemas.robots import available_robots

    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in available_robots()]
    if not names or unknown:
        raise typer.BadParameter(
            f"unknown robot(s) {unknown or text!r} (shipped: {', '.join(available_robots())})",
            param_hint="--robots",
        )
    return names


@app.command()
def bench(
    out: Annotated[Path, typer.Option("--out", "-o", help="bench.json to write")] = Path(
        "bench.json"
    ),
    robots: Annotated[str, typer.Option("--robots", help="comma-separated robots")] = (
        "elbow1,arm5"
    ),
    repeats: Annotated[
        int | None, typer.Option("--repeats", min=1, help="timed calls per figure")
    ] = None,
    quick: Annotated[bool, typer.Option("--quick", help="tiny counts: a run check")] = False,
    bus: Annotated[bool, typer.Option("--bus/--no-bus", help="measure over the bus")] = True,
    profile: Annotated[
        bool,
        typer.Option(
            "--profile",
            help="the floor and the bus run alone, with each process's CPU per frame by leg "
            "and one frame's way across the processes",
        ),
    ] = False,
) -> None:
    """Time every figure against the paper and a naive torch baseline; write bench.json."""
    from dataclasses import replace

    from rich.console import Console

    from bench.profile_report import print_tables
    from bench.report import table
    from bench.run import Options, run

    names = _robots(robots)
    if profile:
        opts = Options.profile(names, bus_seconds=2.0 if quick else 10.0)
    else:
        opts = Options.quick(names, bus) if quick else Options(names, bus=bus)
    if repeats is not None:
        opts = replace(opts, plan=replace(opts.plan, repeats=repeats))
    err = Console(stderr=True)
    doc = run(opts, say=lambda m: err.print(f"[dim]rmae bench: {m}[/dim]"))
    if opts.core:
        table(doc)
    print_tables(doc)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    err.print(f"rmae bench: wrote {out}")


if __name__ == "__main__":
    app()
