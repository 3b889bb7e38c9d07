"""``rmae record``: write live bus traffic to an MCAP file until Ctrl-C or ``--duration``."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(no_args_is_help=False)


@app.command()
def record(
    out: Annotated[Path, typer.Option("--out", "-o", help="MCAP file to write")],
    key: Annotated[list[str] | None, typer.Option("--key", "-k", help="key glob")] = None,
    connect: Annotated[str, typer.Option(help="router endpoint")] = "tcp/127.0.0.1:7447",
    duration_s: Annotated[float | None, typer.Option("--duration", help="seconds")] = None,
    foxglove: Annotated[
        bool, typer.Option("--foxglove", help="store rmae messages as JSON for Foxglove panels")
    ] = False,
) -> None:
    """Record every sample on the given keys (default ``rmae/**``) with its encoding and times."""
    import zenoh

    from bus.service import install_stop_signals
    from bus.tap import BusTap
    from bus.zconfig import build_config
    from schemas.recording import BusRecorder

    stop = threading.Event()
    install_stop_signals(stop)
    deadline = None if duration_s is None else time.monotonic() + duration_s
    with (
        zenoh.open(build_config(connect=[connect])) as session,
        BusRecorder(out, message_encoding="json" if foxglove else "msgpack") as rec,
    ):
        tap = BusTap(session, rec, key or ["rmae/**"])
        typer.echo(f"rmae record: {out} <- {', '.join(key or ['rmae/**'])}; Ctrl-C stops", err=True)
        while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
            stop.wait(0.2)
        tap.close()
        typer.echo(f"rmae record: {rec.count} samples written", err=True)


if __name__ == "__main__":
    app()
