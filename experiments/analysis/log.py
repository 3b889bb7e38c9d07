"""A recording as the events a service saw: sensor frames, latched models and rupture states.

Events keep the file's order, which is the order the recorder received them in (``rmae record``
writes from one queue) or plant time (``rmae sim run``); that is the closest a log comes to the
order a live service saw them in. The robot description is the recorded latched ``spec`` when the
log has one, else the shipped description of the robot the log names.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from schemas import keys
from schemas.codec import BusDecodeError, decode_any
from schemas.messages import (
    AnomalyReport,
    Estimate,
    LatchedSpec,
    ModelUpdate,
    RuptureState,
    SensorFrame,
)
from schemas.recording import BusReader, BusRecord
from schemas.robot import RobotSpec

EventKind = Literal["frame", "model", "rupture"]


class AnalyzeInputError(ValueError):
    """A recording, model or parameter file that cannot be analysed, with the reason."""


@dataclass(frozen=True)
class LogEvent:
    kind: EventKind
    msg: SensorFrame | ModelUpdate | RuptureState


@dataclass
class RecordedLog:
    """What ``rmae analyze`` needs from a recording, plus the live outputs to compare with."""

    path: Path
    spec: RobotSpec
    events: list[LogEvent] = field(default_factory=list)
    live_anomaly: list[AnomalyReport] = field(default_factory=list)
    live_estimates: list[Estimate] = field(default_factory=list)
    truncated: bool = False
    undecodable: int = 0

    @property
    def frames(self) -> list[SensorFrame]:
        return [e.msg for e in self.events if isinstance(e.msg, SensorFrame)]

    @property
    def models(self) -> list[ModelUpdate]:
        return [e.msg for e in self.events if isinstance(e.msg, ModelUpdate)]

    @property
    def live_threshold(self) -> float | None:
        return self.live_anomaly[0].threshold if self.live_anomaly else None

    @property
    def live_method(self) -> str | None:
        return self.live_estimates[0].method if self.live_estimates else None


_TOPICS = ("sensors", "model", "rupture", "anomaly", "estimate", "spec")


def _robot_of(records: list[BusRecord], metadata: dict[str, str], robot: str | None) -> str:
    if robot is not None:
        return robot
    if metadata.get("robot"):
        return metadata["robot"]
    for rec in records:
        if rec.key.endswith("/sensors"):
            return keys.parse(rec.key).robot
    raise AnalyzeInputError("the recording holds no sensor frames (rmae/<robot>/sensors)")


def _spec_of(records: list[BusRecord], robot: str) -> RobotSpec:
    for rec in records:
        if rec.key == keys.spec(robot):
            try:
                msg = decode_any(rec.payload, rec.encoding, key=rec.key)
            except BusDecodeError:
                continue
            assert isinstance(msg, LatchedSpec)
            return msg.spec
    from schemas.robots import load_robot

    try:
        return load_robot(robot)
    except (KeyError, FileNotFoundError, ValueError) as exc:
        raise AnalyzeInputError(f"no recorded spec and no shipped robot {robot!r}: {exc}") from None


def read_log(path: str | Path, robot: str | None = None) -> RecordedLog:
    """Read ``path`` (one pass) for ``robot`` (default: the one the recording names)."""
    path = Path(path)
    if not path.is_file():
        raise AnalyzeInputError(f"recording {path} does not exist")
    reader = BusReader(path)
    records = list(reader.records([f"rmae/*/{t}" for t in _TOPICS]))
    name = _robot_of(records, reader.metadata, robot)
    spec = _spec_of(records, name)
    log = RecordedLog(path, spec, truncated=reader.truncated)
    kinds: dict[str, EventKind] = {
        keys.sensors(name): "frame", keys.model(name): "model", keys.rupture(name): "rupture"
    }  # fmt: skip
    live = {keys.anomaly(name), keys.estimate(name)}
    for rec in records:
        if rec.key not in kinds and rec.key not in live:
            continue
        try:
            msg = decode_any(rec.payload, rec.encoding, key=rec.key, spec=spec)
        except BusDecodeError:
            log.undecodable += 1  # counted and skipped, as a service would drop it
            continue
        if isinstance(msg, AnomalyReport):
            log.live_anomaly.append(msg)
        elif isinstance(msg, Estimate):
            log.live_estimates.append(msg)
        elif isinstance(msg, SensorFrame | ModelUpdate | RuptureState):
            log.events.append(LogEvent(kinds[rec.key], msg))
    if not log.frames:
        raise AnalyzeInputError(f"{path} holds no {keys.sensors(name)} frames")
    return log
