"""``rmae repair`` and ``rmae snapshots``: put a muscle back after a rupture, from the command line.

A repair on a running robot goes: the verifier is put under maintenance (alarms while the module is
swapped are counted, not verified), the muscle is repaired (on the twin by the gateway's
``sim_repair``; on hardware by a person, the command waits for Enter), then the model-store
restores the snapshot it took at the rupture and the verifier declares the muscle intact, which
ends the maintenance. A step that fails stops the sequence and ends the maintenance it began.
"""

from __future__ import annotations

import json
from typing import Annotated, Any

import typer

app = typer.Typer(no_args_is_help=False)

Connect = Annotated[str, typer.Option(help="router endpoint")]
Robot = Annotated[str, typer.Option(help="robot name")]


class RepairStepError(RuntimeError):
    """One step of the repair got no answer or was refused."""


def _ask(session: Any, robot: str, service: str, op: str, msg: Any, timeout_s: float) -> Any:
    from bus import RequestError, request
    from schemas import keys
    from schemas.messages import Reply

    try:
        reply = request(session, keys.svc(robot, service, op), msg, Reply, timeout_s=timeout_s)
    except RequestError as exc:
        raise RepairStepError(f"{service}/{op}: no answer ({exc})") from None
    if not reply.ok:
        raise RepairStepError(f"{service}/{op} refused: {reply.error}")
    return reply


def _fail(exc: RepairStepError) -> typer.Exit:
    typer.echo(f"rmae repair: {exc}", err=True)
    return typer.Exit(1)


@app.command()
def repair(
    muscle: Annotated[int, typer.Option(help="number of the repaired muscle (from 1)")],
    robot: Robot = "elbow1",
    connect: Connect = "tcp/127.0.0.1:7447",
    snapshot: Annotated[str | None, typer.Option(help="snapshot id (default: the latest)")] = None,
    sim: Annotated[bool, typer.Option(help="repair the twin through the sim gateway")] = False,
    yes: Annotated[
        bool, typer.Option("--yes", help="hardware: the module is already back")
    ] = False,
) -> None:
    """Maintenance on, repair, restore the model and declare the muscle intact."""
    import zenoh

    from bus.zconfig import build_config
    from schemas.messages import MaintenanceRequest, RestoreRequest, SimRepairRequest

    with zenoh.open(build_config(connect=[connect])) as session:
        why = f"repairing #{muscle}"
        hold = MaintenanceRequest(hold=True, reason=why)
        try:
            _ask(session, robot, "verifier", "maintenance", hold, 5)
        except RepairStepError as exc:
            raise _fail(exc) from None
        typer.echo(f"maintenance on: the verifier holds its alarms ({why})")
        try:
            if sim:
                _ask(session, robot, "gateway", "sim_repair", SimRepairRequest(muscle=muscle), 5)
                typer.echo(f"twin: muscle #{muscle} repaired and re-tensioned")
            elif not yes:
                typer.prompt(f"repair or replace muscle #{muscle}, then press Enter", default="")
            req = RestoreRequest(snapshot_id=snapshot, repaired_muscles=[muscle])
            reply = _ask(session, robot, "model_store", "restore", req, 15)
            marked = reply.detail.get("verifier")
            if not isinstance(marked, dict):  # the model came back, the muscle is not intact yet
                raise RepairStepError(f"verifier/repaired: {marked or 'no answer'}")
        except (RepairStepError, KeyboardInterrupt, typer.Abort) as exc:
            end = MaintenanceRequest(hold=False, reason=f"{why}: abandoned")
            try:
                _ask(session, robot, "verifier", "maintenance", end, 5)
                typer.echo("maintenance off: the repair was not completed", err=True)
            except RepairStepError as again:
                typer.echo(f"rmae repair: could not end the maintenance: {again}", err=True)
            raise _fail(
                exc if isinstance(exc, RepairStepError) else RepairStepError("interrupted")
            ) from None
        typer.echo(f"restored: {json.dumps(reply.detail, sort_keys=True)}")


@app.command()
def snapshots(robot: Robot = "elbow1", connect: Connect = "tcp/127.0.0.1:7447") -> None:
    """The model-store's snapshots, oldest first."""
    import zenoh

    from bus import RequestError, request
    from bus.zconfig import build_config
    from schemas import keys
    from schemas.messages import SnapshotList, SnapshotListRequest

    with zenoh.open(build_config(connect=[connect])) as session:
        key = keys.svc(robot, "model_store", "list")
        try:
            got = request(session, key, SnapshotListRequest(), SnapshotList, timeout_s=5)
        except RequestError as exc:
            raise _fail(RepairStepError(f"model_store/list: no answer ({exc})")) from None
    if not got.snapshots:
        typer.echo("no snapshots")
    for s in got.snapshots:
        typer.echo(f"{s.snapshot_id}  model v{s.model_version}  r={s.r}  {s.reason}")
