"""Request and reply messages of the services (``rmae/<robot>/svc/<service>/<op>``)."""

from __future__ import annotations

import enum
from typing import Annotated, Any, ClassVar, Literal

from pydantic import Field

from schemas._base import (
    LENGTH_ABS_MAX_MM,
    BusMessage,
    Float,
    MessageCheckError,
    MuscleNumber,
    Name,
    NonNegInt,
    TimeNs,
    Version,
    need_len,
    need_muscle,
    need_muscles,
)
from schemas.robot import RobotSpec

Count = Annotated[int, Field(ge=0, le=2**63 - 1)]
Text = Annotated[str, Field(max_length=10_000)]
ParamValue = float | int | bool | str


class Status(BusMessage):
    """What every service answers on ``svc/<service>/status``."""

    SCHEMA: ClassVar[str] = "rmae.Status"
    service: Name
    msgs_in: Count = 0
    msgs_out: Count = 0
    rejects: dict[str, Count] = Field(
        default_factory=dict, description="rejected messages by reason"
    )
    last_seq: NonNegInt | None = None
    model_version: Version | None = None
    rupture_version: Version | None = None
    detail: dict[str, Any] = Field(default_factory=dict)


class ReplyCode(enum.StrEnum):
    """Why a request was answered ``ok=False``: a caller acts on this, never on the text."""

    OK = "ok"
    NOT_FOUND = "not_found"  # nothing of the kind is there (no model, no snapshot, no state)
    BUSY = "busy"  # the service is doing something that excludes this (a verification)
    REFUSED = "refused"  # not allowed now (authority held by another, a plant refusing)
    MALFORMED = "malformed"  # the request did not decode or does not fit the robot
    NO_DATA = "no_data"  # no fresh data to act on
    FAILED = "failed"  # the handler raised, or a call it depends on failed


class Reply(BusMessage):
    """Generic answer of a request: ``ok``, or a ``code`` and an ``error`` saying why not.

    ``code`` defaults from ``ok`` (OK, else FAILED), so a reply without one still reads."""

    SCHEMA: ClassVar[str] = "rmae.Reply"
    ok: bool
    code: Annotated[ReplyCode, Field(strict=False)] | None = None
    error: Text | None = None
    detail: dict[str, Any] = Field(default_factory=dict)

    def model_post_init(self, context: Any, /) -> None:
        if self.code is None:
            object.__setattr__(self, "code", ReplyCode.OK if self.ok else ReplyCode.FAILED)
        elif (self.code is ReplyCode.OK) != self.ok:
            raise ValueError(f"code {self.code.value} contradicts ok={self.ok}")

    @classmethod
    def fail(cls, code: ReplyCode, error: str, **detail: Any) -> Reply:
        return cls(ok=False, code=code, error=error, detail=detail)


class LatestModelRequest(BusMessage):
    """Ask the model-store for the latest model it keeps (a learner starting without one)."""

    SCHEMA: ClassVar[str] = "rmae.LatestModelRequest"


class KeptRuptureRequest(BusMessage):
    """Ask the model-store for the rupture state it keeps (a verifier starting anew)."""

    SCHEMA: ClassVar[str] = "rmae.KeptRuptureRequest"


class DetectorStateRequest(BusMessage):
    """Ask the model-store for the detector window it keeps (a detector starting anew)."""

    SCHEMA: ClassVar[str] = "rmae.DetectorStateRequest"


class LearnerSamplesRequest(BusMessage):
    """Ask the model-store for the learner's sample store it keeps (a learner starting anew)."""

    SCHEMA: ClassVar[str] = "rmae.LearnerSamplesRequest"


class SnapshotListRequest(BusMessage):
    """Ask the model-store for its snapshots."""

    SCHEMA: ClassVar[str] = "rmae.SnapshotListRequest"


class SnapshotRequest(BusMessage):
    """Ask the model-store to snapshot the current model, saying why."""

    SCHEMA: ClassVar[str] = "rmae.SnapshotRequest"
    reason: Text = "manual"


class SnapshotInfo(BusMessage):
    """One stored snapshot of a model."""

    SCHEMA: ClassVar[str] = "rmae.SnapshotInfo"
    snapshot_id: Name
    model_version: Version
    t_ns: TimeNs
    reason: Text
    r: list[Annotated[int, Field(ge=0, le=1)]]
    sha256: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]

    def check(self, spec: RobotSpec) -> None:
        need_len("r", self.r, spec.M, "M")


class SnapshotList(BusMessage):
    """The model-store's snapshots, oldest first."""

    SCHEMA: ClassVar[str] = "rmae.SnapshotList"
    snapshots: list[SnapshotInfo] = Field(default_factory=list)

    def check(self, spec: RobotSpec) -> None:
        for i, info in enumerate(self.snapshots):
            try:
                info.check(spec)
            except MessageCheckError as exc:
                raise MessageCheckError(f"snapshots.{i}.{exc.field}", exc.reason) from None


class RestoreRequest(BusMessage):
    """Bring back a snapshot (None: the latest) after repair; the muscles listed become intact."""

    SCHEMA: ClassVar[str] = "rmae.RestoreRequest"
    snapshot_id: Name | None = None
    repaired_muscles: list[MuscleNumber] = Field(default_factory=list)

    def check(self, spec: RobotSpec) -> None:
        need_muscles("repaired_muscles", self.repaired_muscles, spec)


class MaintenanceRequest(BusMessage):
    """Hold the verifier off while a muscle module is repaired or replaced on a running robot.

    Repairing changes the tensions the detector sees before the restore request says the muscle
    is intact again, so alarms in between are counted, not verified. The restore ends the hold.
    """

    SCHEMA: ClassVar[str] = "rmae.MaintenanceRequest"
    hold: bool
    reason: str = Field("", max_length=200)

    def check(self, spec: RobotSpec) -> None:
        return None


class VerifyRequest(BusMessage):
    """Run the pull test on these muscles now."""

    SCHEMA: ClassVar[str] = "rmae.VerifyRequest"
    muscles: list[MuscleNumber] = Field(min_length=1)

    def check(self, spec: RobotSpec) -> None:
        need_muscles("muscles", self.muscles, spec)


class SetOffsetRequest(BusMessage):
    """Re-initialise a muscle's length origin: its current length reads ``l_mm`` from now on."""

    SCHEMA: ClassVar[str] = "rmae.SetOffsetRequest"
    muscle: MuscleNumber
    l_mm: Float

    def check(self, spec: RobotSpec) -> None:
        need_muscle("muscle", self.muscle, spec)
        if abs(self.l_mm) > LENGTH_ABS_MAX_MM:
            raise MessageCheckError("l_mm", f"{self.l_mm} beyond ±{LENGTH_ABS_MAX_MM:g} mm")


class AuthorityRequest(BusMessage):
    """Take (or hand back) command authority at the gateway."""

    SCHEMA: ClassVar[str] = "rmae.AuthorityRequest"
    source: Literal["controller", "verifier", "scenario", "manual"]
    take: bool


# how a simulated muscle can fail: (a) the wire cut, (b) its end off (a length-origin offset),
# motor_off: its motor or circuit dead with the wire still attached (the verdict is then (a))
RuptureKind = Literal["a", "b", "motor_off"]
RUPTURE_KINDS: tuple[str, ...] = ("a", "b", "motor_off")


class SimRuptureRequest(BusMessage):
    """Sim only: rupture a muscle: (a) no force, (b) wire end off with a length-origin offset,
    motor_off the motor without current."""

    SCHEMA: ClassVar[str] = "rmae.SimRuptureRequest"
    muscle: MuscleNumber
    kind: RuptureKind
    offset_mm: Float = 0.0

    def check(self, spec: RobotSpec) -> None:
        need_muscle("muscle", self.muscle, spec)
        if abs(self.offset_mm) > LENGTH_ABS_MAX_MM:
            raise MessageCheckError("offset_mm", f"{self.offset_mm} beyond ±{LENGTH_ABS_MAX_MM:g}")


class SimRepairRequest(BusMessage):
    """Sim only: repair a ruptured muscle."""

    SCHEMA: ClassVar[str] = "rmae.SimRepairRequest"
    muscle: MuscleNumber

    def check(self, spec: RobotSpec) -> None:
        need_muscle("muscle", self.muscle, spec)


class SimEffectRequest(BusMessage):
    """Sim only: switch a named physical effect on (with parameters) or off."""

    SCHEMA: ClassVar[str] = "rmae.SimEffectRequest"
    name: Name
    params: dict[str, ParamValue] = Field(default_factory=dict)
    enable: bool = True
