"""``rmae ros2``: the ROS 2 side of the gateway: list a ROS graph on rmw_zenoh, emulate a robot."""

from __future__ import annotations

from typing import Annotated

import typer

app = typer.Typer(no_args_is_help=True, help="ROS 2 robots over rmw_zenoh (no ROS installation).")


@app.command()
def graph(
    connect: Annotated[list[str], typer.Option("--connect", help="zenoh router endpoint")] = [  # noqa: B006
        "tcp/127.0.0.1:7447"
    ],
    domain_id: Annotated[int, typer.Option("--domain-id", min=0, help="ROS_DOMAIN_ID")] = 0,
    timeout_s: Annotated[float, typer.Option("--timeout", help="wait for replies [s]")] = 1.0,
) -> None:
    """List the nodes, publishers and subscriptions that rmw_zenoh's liveliness tokens announce."""
    import zenoh

    from hw_gateway.ros2.node import ros_graph, zenoh_config

    with zenoh.open(zenoh_config("client", connect)) as session:
        entities = ros_graph(session, domain_id, timeout_s=timeout_s)
    if not entities:
        typer.echo(f"no ROS 2 entity on domain {domain_id} via {', '.join(connect)}")
        raise typer.Exit(1)
    for e in sorted(
        entities, key=lambda e: (e.namespace, e.node_name, e.kind.value, e.topic or "")
    ):
        node = f"{e.namespace.rstrip('/')}/{e.node_name}"
        if e.topic is None:
            typer.echo(f"{e.kind.value}  {node}")
        else:
            typer.echo(f"{e.kind.value}  {node}  {e.topic}  {e.ros_type}")


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def emulate(ctx: typer.Context) -> None:
    """Run the ROS 2 robot emulator; options as ``python -m hw_gateway.ros2.emulator --help``."""
    import logging

    from hw_gateway.ros2.emulator import main, parse_args

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    raise typer.Exit(main(parse_args(list(ctx.args))))
