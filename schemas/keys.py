"""Key expressions of the bus, all under ``rmae/<robot>/``, and which message each one carries.

Robot and service names become single key chunks, so they are validated: no ``/``, no wildcard or
zenoh-reserved characters (``* $ # ?``), not empty, not starting with ``@`` (never matched by
``*``/``**``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from fnmatch import fnmatchcase

from schemas._base import BusMessage
from schemas.messages import (
    AnomalyReport,
    DetectorState,
    Estimate,
    JointTarget,
    LatchedSpec,
    LearnerSamples,
    LengthCommand,
    ModelUpdate,
    RuptureState,
    SensorFrame,
)

ROOT = "rmae"
_CHUNK = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,63}$")

# topic chunk → message class it carries
TOPICS: dict[str, type[BusMessage]] = {
    "sensors": SensorFrame,
    "target": JointTarget,
    "command": LengthCommand,
    "estimate": Estimate,
    "anomaly": AnomalyReport,
    "rupture": RuptureState,
    "model": ModelUpdate,
    "spec": LatchedSpec,
    "detector": DetectorState,
    "samples": LearnerSamples,
}
LATCHED_TOPICS = frozenset({"rupture", "model", "spec", "detector", "samples"})


class BadKeyError(ValueError):
    """A robot, service or operation name that cannot be a key chunk."""


def check_chunk(name: str, what: str = "name") -> str:
    """Return ``name`` if it is a safe single key chunk, else raise ``BadKeyError``."""
    if not isinstance(name, str) or not _CHUNK.match(name):
        raise BadKeyError(
            f"{what} {name!r} is not a valid key chunk: use letters, digits, _ . - "
            "(1-64 characters, no leading '@', no '/', '*', '$', '#', '?')"
        )
    return name


def robot_prefix(robot: str) -> str:
    return f"{ROOT}/{check_chunk(robot, 'robot')}"


def topic(robot: str, name: str) -> str:
    """``rmae/<robot>/<name>`` for one of ``TOPICS``."""
    if name not in TOPICS:
        raise BadKeyError(f"unknown topic {name!r}; topics: {sorted(TOPICS)}")
    return f"{robot_prefix(robot)}/{name}"


def sensors(robot: str) -> str:
    return topic(robot, "sensors")


def target(robot: str) -> str:
    return topic(robot, "target")


def command(robot: str) -> str:
    return topic(robot, "command")


def estimate(robot: str) -> str:
    return topic(robot, "estimate")


def anomaly(robot: str) -> str:
    return topic(robot, "anomaly")


def rupture(robot: str) -> str:
    return topic(robot, "rupture")


def model(robot: str) -> str:
    return topic(robot, "model")


def detector_state(robot: str) -> str:
    return topic(robot, "detector")


def learner_samples(robot: str) -> str:
    return topic(robot, "samples")


def spec(robot: str) -> str:
    return topic(robot, "spec")


def svc(robot: str, service: str, op: str) -> str:
    """``rmae/<robot>/svc/<service>/<op>``: a service's request/reply queryable."""
    return f"{robot_prefix(robot)}/svc/{check_chunk(service, 'service')}/{check_chunk(op, 'op')}"


def status(robot: str, service: str) -> str:
    return svc(robot, service, "status")


def alive(robot: str, service: str) -> str:
    """``rmae/<robot>/alive/<service>``: the service's liveliness token."""
    return f"{robot_prefix(robot)}/alive/{check_chunk(service, 'service')}"


def alive_all(robot: str) -> str:
    return f"{robot_prefix(robot)}/alive/*"


def everything(robot: str | None = None) -> str:
    """``rmae/**`` or ``rmae/<robot>/**``."""
    return f"{ROOT}/**" if robot is None else f"{robot_prefix(robot)}/**"


@dataclass(frozen=True)
class ParsedKey:
    robot: str
    kind: str  # a topic name, "svc" or "alive"
    service: str | None = None
    op: str | None = None

    @property
    def message(self) -> type[BusMessage] | None:
        """The class a topic key carries (None for svc/alive keys)."""
        return TOPICS.get(self.kind)


def parse(key: str) -> ParsedKey:
    """Split a concrete bus key; raises ``BadKeyError`` for keys outside the layout."""
    parts = str(key).split("/")
    if len(parts) < 3 or parts[0] != ROOT:
        raise BadKeyError(f"{key!r} is not under {ROOT}/<robot>/")
    robot = check_chunk(parts[1], "robot")
    rest = parts[2:]
    if len(rest) == 1 and rest[0] in TOPICS:
        return ParsedKey(robot, rest[0])
    if len(rest) == 2 and rest[0] == "alive":
        return ParsedKey(robot, "alive", service=check_chunk(rest[1], "service"))
    if len(rest) == 3 and rest[0] == "svc":
        return ParsedKey(robot, "svc", check_chunk(rest[1], "service"), check_chunk(rest[2], "op"))
    raise BadKeyError(f"{key!r} is not a known rmae key")


def matches(pattern: str, key: str) -> bool:
    """Whether concrete ``key`` matches a key glob: ``*`` is one chunk, ``**`` any number of
    chunks (including none), and shell wildcards work inside a chunk (``sens*``)."""
    return _match(pattern.split("/"), key.split("/"))


def _match(pat: list[str], parts: list[str]) -> bool:
    if not pat:
        return not parts
    head, rest = pat[0], pat[1:]
    if head == "**":
        return any(_match(rest, parts[i:]) for i in range(len(parts) + 1))
    if not parts:
        return False
    return fnmatchcase(parts[0], head) and _match(rest, parts[1:])
