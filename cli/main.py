"""Entry point of the ``rmae`` command: each area registers its group here."""

from __future__ import annotations

import importlib

import typer

app = typer.Typer(
    help="RMAE bus: keep a musculoskeletal robot moving when a redundant muscle breaks.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)

# (module, attribute, group name or None to merge commands at the top level)
_GROUPS: list[tuple[str, str, str | None]] = [
    ("cli.sim", "app", "sim"),
    ("cli.gap", "app", "gap"),
    ("cli.up", "app", None),
    ("cli.record", "app", None),
    ("cli.analyze", "app", None),
    ("cli.serve", "app", None),
    ("cli.demo", "app", None),
    ("cli.scenario", "app", "scenario"),
    ("cli.bench", "app", None),
    ("cli.ros2", "app", "ros2"),
    ("cli.experiment", "app", "experiment"),
    ("cli.repair", "app", None),
    ("cli.chaos", "app", None),
]

for _module, _attr, _name in _GROUPS:
    _sub = getattr(importlib.import_module(_module), _attr)
    if _name is None:
        app.registered_commands.extend(_sub.registered_commands)
    else:
        app.add_typer(_sub, name=_name)


if __name__ == "__main__":
    app()
