"""``rmae up``: run compose.yaml's services as local processes around a Python zenoh router."""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from launcher import Launcher

app = typer.Typer(no_args_is_help=False)


def _parse_env(items: list[str]) -> dict[str, str]:
    env = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise typer.BadParameter(f"{item!r} is not KEY=VALUE", param_hint="--env")
        env[key] = value
    return env


def _print_statuses(launcher: Launcher) -> None:
    """One line per live service: counters and versions, as a record of the run."""
    from bus import request
    from schemas import keys
    from schemas.messages import Status

    robot = launcher.robot
    with launcher.session() as session:
        replies = session.liveliness().get(keys.alive_all(robot), timeout=1.0)
        names = sorted(str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok)
        for name in names:
            try:
                st = request(session, keys.status(robot, name), None, Status, 1.0)
            except Exception as exc:
                typer.echo(f"  {name:<12} no status: {exc}", err=True)
                continue
            typer.echo(
                f"  {name:<12} in {st.msgs_in:>7}  out {st.msgs_out:>7}  rejects {st.rejects}  "
                f"model v{st.model_version}  rupture v{st.rupture_version}",
                err=True,
            )


@app.command()
def up(
    profile: Annotated[str, typer.Option(help="compose profile: sim or hw gateway")] = "sim",
    lockstep: Annotated[bool, typer.Option(help="lock-step plant time (sim)")] = False,
    robot: Annotated[str | None, typer.Option(help="robot name (RMAE_ROBOT)")] = None,
    compose_file: Annotated[
        Path | None, typer.Option("--compose-file", "-f", help="default: ./compose.yaml")
    ] = None,
    service: Annotated[list[str] | None, typer.Option("--service", "-s", help="only these")] = None,
    env: Annotated[list[str] | None, typer.Option("--env", "-e", help="KEY=VALUE for all")] = None,
    state_dir: Annotated[Path | None, typer.Option(help="where named volumes live")] = None,
    duration_s: Annotated[
        float | None, typer.Option("--duration", help="stop after, seconds")
    ] = None,
    stop_timeout_s: Annotated[
        float, typer.Option("--stop-timeout", help="SIGTERM grace, seconds")
    ] = 5.0,
    no_color: Annotated[bool, typer.Option("--no-color")] = False,
) -> None:
    """Start the router and every service of the profile; Ctrl-C stops them all."""
    from bus.service import install_stop_signals
    from launcher import ComposeError, Launcher

    try:
        launcher = Launcher(
            compose_file,
            profile=profile,
            lockstep=lockstep,
            robot=robot,
            services=service or None,
            env=_parse_env(env or []),
            state_dir=state_dir,
            stop_timeout_s=stop_timeout_s,
            color=False if no_color else None,
        )
    except ComposeError as exc:
        typer.echo(f"rmae up: {exc}", err=True)
        raise typer.Exit(2) from None
    if not launcher.services:
        typer.echo(f"rmae up: profile {profile!r} selects no services", err=True)
        raise typer.Exit(2)
    stop = threading.Event()
    install_stop_signals(stop)
    deadline = None if duration_s is None else time.monotonic() + duration_s
    try:
        with launcher:
            typer.echo(f"rmae up: router on {launcher.endpoint}; Ctrl-C stops", err=True)
            while not stop.is_set() and not launcher.failed.is_set():
                if deadline is not None and time.monotonic() >= deadline:
                    break
                stop.wait(0.2)
            _print_statuses(launcher)
    except Exception as exc:  # a process that could not start at all
        typer.echo(f"rmae up: {exc}", err=True)
        raise typer.Exit(1) from None
    if launcher.failed.is_set():
        typer.echo("rmae up: stopped because a service died (see above)", err=True)
        raise typer.Exit(1)
    typer.echo("rmae up: all stopped", err=True)


if __name__ == "__main__":
    sys.exit(app())
