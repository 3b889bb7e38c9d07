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
    """One line per service: its state and restarts under the launcher, then (if it answers)
    its counters and versions, as a record of the run."""
    from bus import request
    from schemas import keys
    from schemas.messages import Status

    if not launcher.secure:
        typer.echo("  INSECURE: this bus was open to anyone who could reach it", err=True)
    robot = launcher.robot
    runs = launcher.states()
    with launcher.session() as session:
        replies = session.liveliness().get(keys.alive_all(robot), timeout=1.0)
        names = sorted(str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok)
        for name, run in runs.items():
            last = "" if run.last_exit is None else f", last exit {run.last_exit}"
            typer.echo(f"  [{name}] {run.state}, restarts {run.restarts}{last}", err=True)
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
    insecure: Annotated[
        bool, typer.Option("--insecure", help="an open bus: no identities, no access control")
    ] = False,
    credentials_dir: Annotated[
        Path | None,
        typer.Option(help="the identities' files (default ~/.config/rmae/credentials)"),
    ] = None,
    tls_cert: Annotated[Path | None, typer.Option(help="router certificate: a tls/ bus")] = None,
    tls_key: Annotated[Path | None, typer.Option(help="router private key")] = None,
    tls_ca: Annotated[Path | None, typer.Option(help="CA the clients check it against")] = None,
    abort_on_exit: Annotated[
        bool, typer.Option(help="stop everything when a service exits and is not restarted")
    ] = False,
    status_every_s: Annotated[
        float | None, typer.Option("--status-every", help="print the status lines every S s")
    ] = None,
) -> None:
    """Start the router and every service of the profile, restarting them as compose.yaml's
    ``restart`` says; Ctrl-C stops them all."""
    from bus.credentials import CredentialsError, TlsFiles
    from bus.service import install_stop_signals
    from launcher import ComposeError, Launcher

    if (tls_cert is None) != (tls_key is None):
        raise typer.BadParameter("--tls-cert and --tls-key go together", param_hint="--tls-cert")
    tls = TlsFiles(tls_cert, tls_key, tls_ca) if tls_cert and tls_key else None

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
            secure=not insecure,
            credentials_dir=credentials_dir,
            tls=tls,
        )
    except ComposeError as exc:
        typer.echo(f"rmae up: {exc}", err=True)
        raise typer.Exit(2) from None
    if not launcher.services:
        typer.echo(f"rmae up: profile {profile!r} selects no services", err=True)
        raise typer.Exit(2)
    if insecure:
        typer.echo(
            "rmae up: WARNING --insecure: an open bus, anyone who reaches the router may read, "
            "command the robot and declare a rupture",
            err=True,
        )
    stop = threading.Event()
    install_stop_signals(stop)
    deadline = None if duration_s is None else time.monotonic() + duration_s
    next_status = None if status_every_s is None else time.monotonic() + status_every_s
    try:
        with launcher:
            mode = "INSECURE, open bus" if insecure else f"secured, {launcher.credentials_dir}"
            typer.echo(f"rmae up: router on {launcher.endpoint} ({mode}); Ctrl-C stops", err=True)
            while not stop.is_set():
                if abort_on_exit and launcher.failed.is_set():
                    break
                if deadline is not None and time.monotonic() >= deadline:
                    break
                if next_status is not None and time.monotonic() >= next_status:
                    _print_statuses(launcher)
                    next_status = time.monotonic() + (status_every_s or 0.0)
                stop.wait(0.2)
            _print_statuses(launcher)
    except (CredentialsError, ComposeError) as exc:
        typer.echo(f"rmae up: {exc}", err=True)
        raise typer.Exit(2) from None
    except Exception as exc:  # a process that could not start at all
        typer.echo(f"rmae up: {exc}", err=True)
        raise typer.Exit(1) from None
    if launcher.failed.is_set():
        typer.echo("rmae up: stopped; a service exited and was not restarted (see above)", err=True)
        raise typer.Exit(1)
    typer.echo("rmae up: all stopped", err=True)


if __name__ == "__main__":
    sys.exit(app())
