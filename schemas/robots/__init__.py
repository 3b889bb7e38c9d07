"""Shipped robot descriptions, one JSON file each, loaded as validated ``RobotSpec``."""

from __future__ import annotations

from functools import cache
from pathlib import Path

from schemas.robot import RobotSpec

_HERE = Path(__file__).parent


def available_robots() -> list[str]:
    """Names of the shipped descriptions (``elbow1``, ``arm5``, ...)."""
    return sorted(p.stem for p in _HERE.glob("*.json"))


@cache
def load_robot(name: str) -> RobotSpec:
    """The shipped description ``name``; a path to a JSON file works too."""
    path = Path(name)
    if not path.suffix:
        path = _HERE / f"{name}.json"
        if not path.exists():
            raise KeyError(f"unknown robot {name!r}; shipped robots: {available_robots()}")
    return RobotSpec.model_validate_json(path.read_text())
