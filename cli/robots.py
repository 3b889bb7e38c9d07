"""The robot a command names (a shipped name or a JSON file), or the whole reason it is refused.

A description that fails validation is refused with every error pydantic found, each with its
field path, message and the value it got, not only the first line of the exception.
"""

from __future__ import annotations

from typing import Any

import typer


def robot_spec(robot: str, option: str = "--robot") -> Any:
    """The ``RobotSpec`` that ``robot`` names; a ``typer.BadParameter`` saying why not."""
    from pydantic import ValidationError

    from schemas.robots import available_robots, load_robot

    try:
        return load_robot(robot)
    except KeyError:
        msg = f"unknown robot {robot!r} (shipped: {', '.join(available_robots())})"
        raise typer.BadParameter(msg, param_hint=option) from None
    except ValidationError as exc:
        lines = [f"{robot}: {exc.error_count()} validation error(s) for {exc.title}"]
        for err in exc.errors(include_url=False):
            where = ".".join(str(p) for p in err["loc"]) or "(top level)"
            lines.append(f"  {where}: {err['msg']} (got {err.get('input')!r:.80})")
        raise typer.BadParameter("\n".join(lines), param_hint=option) from None
    except (OSError, ValueError) as exc:
        raise typer.BadParameter(f"{robot}: {exc}", param_hint=option) from None
