"""Every message on the RMAE bus, as frozen pydantic models in physical units.

Each message class names its wire schema (``SCHEMA``) and ``VERSION``; the codec tags payloads with
both. Field validation here is robot-independent (types, finite floats, signs, equal list lengths);
``check(spec)`` adds what needs the robot: lengths against D and M, value ranges, muscle numbers.
Range checks are sanity bands that reject absurd data; the gateway enforces the real safety limits.
"""

from __future__ import annotations

import hashlib
from typing import Annotated, ClassVar, Literal

from pydantic import Field, model_validator

from schemas._base import (
    LENGTH_ABS_MAX_MM,
    MODEL_BLOB_MAX_BYTES,
    TENSION_MAX_FACTOR,
    TENSION_TOLERANCE_N,
    THETA_ESTIMATE_MARGIN_RAD,
    THETA_MEASURED_MARGIN_RAD,
    THETA_TARGET_MARGIN_RAD,
    TORQUE_ABS_MAX_NM,
    BusMessage,
    Float,
    MessageCheckError,
    MuscleNumber,
    Name,
    NonNegInt,
    TimeNs,
    Version,
    command_band_mm,
    need_band,
    need_len,
    need_muscles,
    need_theta,
    same_len,
)
from schemas._services import (
    RUPTURE_KINDS,
    AuthorityRequest,
    DetectorStateRequest,
    KeptRuptureRequest,
    LatestModelRequest,
    LearnerSamplesRequest,
    MaintenanceRequest,
    Reply,
    ReplyCode,
    RestoreRequest,
    RuptureKind,
    SetOffsetRequest,
    SimEffectRequest,
    SimRepairRequest,
    SimRuptureRequest,
    SnapshotInfo,
    SnapshotList,
    SnapshotListRequest,
    SnapshotRequest,
    Status,
    VerifyRequest,
)
from schemas.robot import RobotSpec

# ---------------------------------------------------------------- streaming messages


class SensorFrame(BusMessage):
    """One gateway reading per control period (``rmae/<robot>/sensors``)."""

    SCHEMA: ClassVar[str] = "rmae.SensorFrame"
    robot: Name
    seq: NonNegInt
    t_ns: TimeNs = Field(description="plant time")
    theta_rad: list[Float] | None = Field(description="joint angles; None if not measured")
    tension_n: list[Float]
    length_mm: list[Float]
    source: Literal["sim", "hw", "replay"]
    epoch_ns: TimeNs = Field(
        0, description="when the gateway that sent it started (wall clock): seq counts anew"
    )

    @model_validator(mode="after")
    def _lengths(self) -> SensorFrame:
        same_len(self, "tension_n", "length_mm")
        return self

    def check(self, spec: RobotSpec) -> None:
        if self.robot != spec.name:
            raise MessageCheckError("robot", f"frame is for {self.robot!r}, bus is {spec.name!r}")
        need_theta("theta_rad", self.theta_rad, spec, THETA_MEASURED_MARGIN_RAD)
        need_len("tension_n", self.tension_n, spec.M, "M")
        need_len("length_mm", self.length_mm, spec.M, "M")
        f_max = TENSION_MAX_FACTOR * spec.control.tension_max_n
        need_band("tension_n", self.tension_n, -TENSION_TOLERANCE_N, f_max)
        need_band("length_mm", self.length_mm, -LENGTH_ABS_MAX_MM, LENGTH_ABS_MAX_MM)


class JointTarget(BusMessage):
    """A posture to reach (``rmae/<robot>/target``), optionally with the torque to hold it."""

    SCHEMA: ClassVar[str] = "rmae.JointTarget"
    seq: NonNegInt
    t_ns: TimeNs
    theta_ref_rad: list[Float]
    tau_ref_nm: list[Float] | None = None
    source: Name = "scenario"

    @model_validator(mode="after")
    def _lengths(self) -> JointTarget:
        same_len(self, "theta_ref_rad", "tau_ref_nm")
        return self

    def check(self, spec: RobotSpec) -> None:
        need_theta("theta_ref_rad", self.theta_ref_rad, spec, THETA_TARGET_MARGIN_RAD)
        need_len("tau_ref_nm", self.tau_ref_nm, spec.D, "D")
        need_band("tau_ref_nm", self.tau_ref_nm, -TORQUE_ABS_MAX_NM, TORQUE_ABS_MAX_NM)


class LengthCommand(BusMessage):
    """Target muscle lengths (``rmae/<robot>/command``) answering sensor frame ``answers_seq``."""

    SCHEMA: ClassVar[str] = "rmae.LengthCommand"
    seq: NonNegInt
    answers_seq: NonNegInt = Field(description="seq of the sensor frame this command answers")
    t_ns: TimeNs
    l_ref_mm: list[Float]
    source: Literal["controller", "verifier", "scenario", "manual"]

    def check(self, spec: RobotSpec) -> None:
        need_len("l_ref_mm", self.l_ref_mm, spec.M, "M")
        need_band("l_ref_mm", self.l_ref_mm, *command_band_mm(spec))


class Estimate(BusMessage):
    """Estimated joint angles (``rmae/<robot>/estimate``)."""

    SCHEMA: ClassVar[str] = "rmae.Estimate"
    answers_seq: NonNegInt
    t_ns: TimeNs
    theta_est_rad: list[Float]
    method: Literal["plain", "A", "A_prime"]

    def check(self, spec: RobotSpec) -> None:
        need_theta("theta_est_rad", self.theta_est_rad, spec, THETA_ESTIMATE_MARGIN_RAD)


class AnomalyReport(BusMessage):
    """Per-muscle anomaly scores d_j and the muscles above threshold (``rmae/<robot>/anomaly``)."""

    SCHEMA: ClassVar[str] = "rmae.AnomalyReport"
    answers_seq: NonNegInt
    t_ns: TimeNs
    d: list[Annotated[float, Field(ge=0.0, allow_inf_nan=False)]] = Field(
        description="anomaly score per muscle, in muscle order"
    )
    flagged: list[MuscleNumber] = Field(
        description="muscle numbers with an alarm: d_j > threshold, or raised by the guard"
    )
    threshold: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
    guard: list[MuscleNumber] = Field(
        default_factory=list, description="muscles the model-free guard raised (robot.guard)"
    )
    suspect: list[MuscleNumber] = Field(
        default_factory=list,
        description="muscles that read as possibly broken in this frame: it teaches nothing",
    )
    model_ready: bool | None = Field(None, description="whether d_j came from a built model")

    def check(self, spec: RobotSpec) -> None:
        need_len("d", self.d, spec.M, "M")
        need_muscles("flagged", self.flagged, spec)
        need_muscles("guard", self.guard, spec)
        need_muscles("suspect", self.suspect, spec)

    def raised_by(self, number: int) -> str:
        """Who raised muscle ``number``'s alarm: "model", "guard" or "both" ("" if nobody)."""
        by_model = number in self.flagged and self.d[number - 1] > self.threshold
        by_guard = number in self.guard
        return {(True, True): "both", (True, False): "model", (False, True): "guard"}.get(
            (by_model, by_guard), ""
        )


Row = Annotated[list[Float], Field(max_length=64)]


class DetectorState(BusMessage):
    """The detector's anomaly-model window (``rmae/<robot>/detector``, latched; kept by the
    model-store), so that a restarted detector is ready at once. Samples in physical units."""

    SCHEMA: ClassVar[str] = "rmae.DetectorState"
    t_ns: TimeNs
    model_version: Version
    rupture_version: Version | None = None
    tension_n: list[Row] = Field(default_factory=list, max_length=100_000)
    length_mm: list[Row] = Field(default_factory=list, max_length=100_000)

    def check(self, spec: RobotSpec) -> None:
        if len(self.tension_n) != len(self.length_mm):
            raise MessageCheckError("length_mm", "not as many rows as tension_n")
        for name, rows in (("tension_n", self.tension_n), ("length_mm", self.length_mm)):
            for k, row in enumerate(rows):
                need_len(f"{name}.{k}", row, spec.M, "M")


class LearnerSamples(BusMessage):
    """The learner's sample store (``rmae/<robot>/samples``, latched; kept by the model-store),
    published whenever a sample is stored or the store is dropped, so that a restarted learner
    carries on with the samples it had. Rows in physical units (θ [rad], f [N], l [mm])."""

    SCHEMA: ClassVar[str] = "rmae.LearnerSamples"
    t_ns: TimeNs
    model_version: Version
    rupture_version: Version | None = None
    theta_rad: list[Row] = Field(default_factory=list, max_length=100_000)
    tension_n: list[Row] = Field(default_factory=list, max_length=100_000)
    length_mm: list[Row] = Field(default_factory=list, max_length=100_000)

    def check(self, spec: RobotSpec) -> None:
        n = len(self.theta_rad)
        if not len(self.tension_n) == len(self.length_mm) == n:
            raise MessageCheckError("tension_n", "not as many rows as theta_rad and length_mm")
        for k, row in enumerate(self.theta_rad):
            need_len(f"theta_rad.{k}", row, spec.D, "D")
        for name, rows in (("tension_n", self.tension_n), ("length_mm", self.length_mm)):
            for k, row in enumerate(rows):
                need_len(f"{name}.{k}", row, spec.M, "M")


MuscleState = Literal["intact", "a", "b", "c"]


class RuptureState(BusMessage):
    """The verifier's verdict per muscle (``rmae/<robot>/rupture``, latched).

    ``r`` is 0 for a ruptured muscle (state "a") and 1 otherwise; "b" (length origin offset) and
    "c" (false alarm) leave the muscle working.
    """

    SCHEMA: ClassVar[str] = "rmae.RuptureState"
    version: Version
    t_ns: TimeNs
    r: list[Annotated[int, Field(ge=0, le=1)]]
    states: list[MuscleState]
    offsets_mm: list[Float]
    reason: Annotated[str, Field(max_length=2000)] = ""

    @model_validator(mode="after")
    def _consistent(self) -> RuptureState:
        same_len(self, "r", "states", "offsets_mm")
        for i, (r, s) in enumerate(zip(self.r, self.states, strict=True)):
            if (r == 0) != (s == "a"):
                raise ValueError(f"muscle index {i}: r={r} contradicts state {s!r}")
        if self.r and not any(self.r):
            # RMAE masks a ruptured muscle's inputs: with none left there is no robot to drive
            raise ValueError("every muscle is marked ruptured (r all 0)")
        return self

    def check(self, spec: RobotSpec) -> None:
        need_len("r", self.r, spec.M, "M")
        need_band("offsets_mm", self.offsets_mm, -LENGTH_ABS_MAX_MM, LENGTH_ABS_MAX_MM)

    @classmethod
    def all_intact(cls, spec: RobotSpec, t_ns: int = 0) -> RuptureState:
        """Version 0: every muscle intact."""
        m = spec.M
        return cls(version=0, t_ns=t_ns, r=[1] * m, states=["intact"] * m, offsets_mm=[0.0] * m)


class ModelUpdate(BusMessage):
    """A trained RMAE network (``rmae/<robot>/model``, latched); ``blob`` is its serialized form."""

    SCHEMA: ClassVar[str] = "rmae.ModelUpdate"
    version: Version
    t_ns: TimeNs
    robot: Name
    D: Annotated[int, Field(ge=1, le=1000)]
    M: Annotated[int, Field(ge=1, le=1000)]
    r: list[Annotated[int, Field(ge=0, le=1)]] = Field(
        description="rupture vector it was trained with"
    )
    origin: Literal["initial", "online", "restored"]
    blob: Annotated[bytes, Field(max_length=MODEL_BLOB_MAX_BYTES)]
    sha256: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]

    @model_validator(mode="after")
    def _digest(self) -> ModelUpdate:
        if len(self.r) != self.M:
            raise ValueError(f"r has {len(self.r)} values, M={self.M}")
        if hashlib.sha256(self.blob).hexdigest() != self.sha256:
            raise ValueError("sha256 does not match blob")
        return self

    def check(self, spec: RobotSpec) -> None:
        if self.robot != spec.name:
            raise MessageCheckError("robot", f"model is for {self.robot!r}, bus is {spec.name!r}")
        if self.D != spec.D:
            raise MessageCheckError("D", f"model has D={self.D}, robot has D={spec.D}")
        if self.M != spec.M:
            raise MessageCheckError("M", f"model has M={self.M}, robot has M={spec.M}")

    @staticmethod
    def digest(blob: bytes) -> str:
        return hashlib.sha256(blob).hexdigest()


class LatchedSpec(BusMessage):
    """The robot description the gateway serves (``rmae/<robot>/spec``, latched)."""

    SCHEMA: ClassVar[str] = "rmae.RobotSpec"
    t_ns: TimeNs = 0
    spec: RobotSpec

    def check(self, spec: RobotSpec) -> None:
        if self.spec.name != spec.name:
            raise MessageCheckError("spec.name", f"{self.spec.name!r} is not {spec.name!r}")


ALL_MESSAGES: tuple[type[BusMessage], ...] = (
    SensorFrame,
    JointTarget,
    LengthCommand,
    Estimate,
    AnomalyReport,
    RuptureState,
    ModelUpdate,
    LatchedSpec,
    DetectorState,
    LearnerSamples,
    Status,
    Reply,
    LatestModelRequest,
    KeptRuptureRequest,
    DetectorStateRequest,
    LearnerSamplesRequest,
    SnapshotListRequest,
    SnapshotRequest,
    SnapshotInfo,
    SnapshotList,
    RestoreRequest,
    VerifyRequest,
    MaintenanceRequest,
    SetOffsetRequest,
    AuthorityRequest,
    SimRuptureRequest,
    SimRepairRequest,
    SimEffectRequest,
)
BY_SCHEMA: dict[str, type[BusMessage]] = {c.SCHEMA: c for c in ALL_MESSAGES}

__all__ = [
    "ALL_MESSAGES",
    "AnomalyReport",
    "AuthorityRequest",
    "BY_SCHEMA",
    "BusMessage",
    "DetectorState",
    "Estimate",
    "JointTarget",
    "LatchedSpec",
    "LearnerSamples",
    "LearnerSamplesRequest",
    "LengthCommand",
    "MaintenanceRequest",
    "MessageCheckError",
    "ModelUpdate",
    "MuscleState",
    "DetectorStateRequest",
    "KeptRuptureRequest",
    "LatestModelRequest",
    "RUPTURE_KINDS",
    "Reply",
    "ReplyCode",
    "SnapshotListRequest",
    "RestoreRequest",
    "RuptureKind",
    "RuptureState",
    "SensorFrame",
    "SetOffsetRequest",
    "SimEffectRequest",
    "SimRepairRequest",
    "SimRuptureRequest",
    "SnapshotInfo",
    "SnapshotList",
    "SnapshotRequest",
    "Status",
    "VerifyRequest",
]
