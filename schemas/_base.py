"""Shared base of the bus messages: the strict model base, field types, spec-check helpers."""

from __future__ import annotations

from typing import Annotated, Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field

from schemas.robot import RobotSpec

# Sanity bands (not safety limits): values beyond these are corrupt, not merely unsafe.
TENSION_TOLERANCE_N = 5.0  # load cells read slightly negative around zero
TENSION_MAX_FACTOR = 3.0  # a tension above factor x tension_max_n is not a reading
LENGTH_ABS_MAX_MM = 10_000.0  # no muscle is 10 m long
THETA_MEASURED_MARGIN_RAD = 1.0  # measured angles may overshoot soft joint limits
THETA_TARGET_MARGIN_RAD = 0.1
THETA_ESTIMATE_MARGIN_RAD = 3.2
TORQUE_ABS_MAX_NM = 10_000.0
MODEL_BLOB_MAX_BYTES = 64 * 1024 * 1024

NonNegInt = Annotated[int, Field(ge=0, le=2**63 - 1)]
TimeNs = Annotated[int, Field(ge=0, le=2**63 - 1, description="nanoseconds")]
Version = Annotated[int, Field(ge=0, le=2**63 - 1)]
MuscleNumber = Annotated[int, Field(ge=1, le=10_000, description="paper numbering, from 1")]
Name = Annotated[str, Field(min_length=1, max_length=200)]
Float = Annotated[float, Field(allow_inf_nan=False)]


class MessageCheckError(ValueError):
    """A message does not fit the robot it travels for (shape or range)."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


class BusMessage(BaseModel):
    """Base of every bus message: frozen, no extra fields, strict types, finite floats."""

    model_config = ConfigDict(
        frozen=True,
        extra="forbid",
        strict=True,
        allow_inf_nan=False,
        ser_json_bytes="base64",  # JSON views (recordings for Foxglove) carry blobs as base64
        val_json_bytes="base64",
    )
    SCHEMA: ClassVar[str] = ""
    VERSION: ClassVar[int] = 1

    def check(self, spec: RobotSpec) -> None:
        """Validate against ``spec``; raises ``MessageCheckError``. Default: nothing robot-bound."""


# ---------------------------------------------------------------- spec-bound helpers


def need_len(field: str, values: list[Any] | None, n: int, what: str) -> None:
    if values is not None and len(values) != n:
        raise MessageCheckError(field, f"has {len(values)} values, robot has {what}={n}")


def need_band(field: str, values: list[float] | None, lo: float, hi: float) -> None:
    for i, v in enumerate(values or []):
        if not lo <= v <= hi:
            raise MessageCheckError(f"{field}.{i}", f"{v} outside [{lo:g}, {hi:g}]")


def need_theta(field: str, values: list[float] | None, spec: RobotSpec, margin: float) -> None:
    need_len(field, values, spec.D, "D")
    for i, (v, (lo, hi)) in enumerate(zip(values or [], spec.joint_ranges_rad(), strict=False)):
        if not lo - margin <= v <= hi + margin:
            raise MessageCheckError(
                f"{field}.{i}", f"{v} rad outside joint range [{lo:g}, {hi:g}] ± {margin:g}"
            )


def need_muscles(field: str, numbers: list[int], spec: RobotSpec) -> None:
    known = set(spec.muscle_numbers)
    for i, n in enumerate(numbers):
        if n not in known:
            raise MessageCheckError(f"{field}.{i}", f"robot has no muscle #{n}")


def need_muscle(field: str, number: int, spec: RobotSpec) -> None:
    if number not in spec.muscle_numbers:
        raise MessageCheckError(field, f"robot has no muscle #{number}")


def command_band_mm(spec: RobotSpec) -> tuple[float, float]:
    lo, hi = spec.control.length_range_mm
    span = hi - lo
    return lo - span, hi + span


def same_len(model: BaseModel, *fields: str) -> None:
    lengths = {f: len(getattr(model, f)) for f in fields if getattr(model, f) is not None}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"lists must have equal lengths, got {lengths}")
