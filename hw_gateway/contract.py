"""The Plant contract every gateway backend fulfils, with an explicit lifecycle and result values.

Lifecycle (after ros2_control's hardware interface)::

    UNCONFIGURED --configure--> INACTIVE --activate--> ACTIVE
    ACTIVE --deactivate--> INACTIVE --shutdown--> FINALIZED   (shutdown works from any state)

Inside the control loop nothing raises: ``read``, ``write`` and ``advance`` return a ``Result``
whose ``code`` says what happened. Length commands are refused unless the plant is ACTIVE.
Sim-only operations (rupture, repair, effects) are a separate capability (``SimControls``), so the
hardware backends simply do not offer them.
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from schemas.robot import RobotSpec


class Lifecycle(enum.StrEnum):
    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    FINALIZED = "finalized"


class Code(enum.StrEnum):
    OK = "ok"
    REFUSED_STATE = "refused_state"  # the call is not allowed in the current lifecycle state
    INVALID = "invalid"  # the argument is malformed (shape, NaN) and was not acted on
    UNSUPPORTED = "unsupported"  # the backend cannot do this (e.g. a rupture on hardware)
    ERROR = "error"  # the backend failed; details in ``reason``


@dataclass(frozen=True)
class Result:
    """What a contract call did. ``ok`` is the only success; ``reason`` explains the rest."""

    code: Code = Code.OK
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.code is Code.OK


OK = Result()


@dataclass(frozen=True)
class Reading:
    """One sensor sample in physical units, as the robot measures it (no ground truth)."""

    t_ns: int
    theta_rad: np.ndarray | None  # joint angles, or None when the robot does not measure them
    tension_n: np.ndarray
    length_mm: np.ndarray


@dataclass(frozen=True)
class ReadResult:
    result: Result
    reading: Reading | None = None


@runtime_checkable
class SimControls(Protocol):
    """Sim-only controls, offered by simulated backends alone (never by hardware)."""

    def inject_rupture(
        self, number: int, kind: str, offset_mm: float = 0.0, hold_length_mm: float | None = None
    ) -> Result: ...

    def repair(self, number: int) -> Result: ...

    def set_effect(self, name: str, params: dict[str, Any], enable: bool = True) -> Result: ...


@dataclass
class _LifecycleGuard:
    state: Lifecycle = Lifecycle.UNCONFIGURED
    history: list[Lifecycle] = field(default_factory=list)

    def move(self, allowed_from: tuple[Lifecycle, ...], to: Lifecycle, op: str) -> Result:
        if self.state not in allowed_from:
            return Result(Code.REFUSED_STATE, f"{op} not allowed while {self.state.value}")
        self.state = to
        self.history.append(to)
        return OK


class Plant(ABC):
    """Base of every backend: the lifecycle is handled here, the plant in the ``_do_*`` hooks."""

    def __init__(self, spec: RobotSpec) -> None:
        self.spec = spec
        self._life = _LifecycleGuard()

    @property
    def state(self) -> Lifecycle:
        return self._life.state

    @property
    def period_s(self) -> float:
        return self.spec.control.period_s

    # --- lifecycle -------------------------------------------------------------------------
    def configure(self) -> Result:
        if self.state is not Lifecycle.UNCONFIGURED:
            return Result(Code.REFUSED_STATE, f"configure not allowed while {self.state.value}")
        res = self._guard(self._do_configure, "configure")
        return (
            self._life.move((Lifecycle.UNCONFIGURED,), Lifecycle.INACTIVE, "configure")
            if res.ok
            else res
        )

    def activate(self) -> Result:
        if self.state is not Lifecycle.INACTIVE:
            return Result(Code.REFUSED_STATE, f"activate not allowed while {self.state.value}")
        res = self._guard(self._do_activate, "activate")
        return (
            self._life.move((Lifecycle.INACTIVE,), Lifecycle.ACTIVE, "activate") if res.ok else res
        )

    def deactivate(self) -> Result:
        if self.state is not Lifecycle.ACTIVE:
            return Result(Code.REFUSED_STATE, f"deactivate not allowed while {self.state.value}")
        self._do_deactivate()
        return self._life.move((Lifecycle.ACTIVE,), Lifecycle.INACTIVE, "deactivate")

    def shutdown(self) -> Result:
        if self.state is Lifecycle.FINALIZED:
            return Result(Code.REFUSED_STATE, "already finalized")
        if self.state is Lifecycle.ACTIVE:
            self._do_deactivate()
        self._do_shutdown()
        everything = (Lifecycle.UNCONFIGURED, Lifecycle.INACTIVE, Lifecycle.ACTIVE)
        return self._life.move(everything, Lifecycle.FINALIZED, "shutdown")

    # --- loop ------------------------------------------------------------------------------
    def read(self) -> ReadResult:
        if self.state not in (Lifecycle.INACTIVE, Lifecycle.ACTIVE):
            return ReadResult(
                Result(Code.REFUSED_STATE, f"read not allowed while {self.state.value}")
            )
        try:
            return ReadResult(OK, self._do_read())
        except Exception as exc:  # a backend failure becomes a value, the loop decides
            return ReadResult(Result(Code.ERROR, f"read failed: {exc}"))

    def write(self, l_ref_mm: np.ndarray) -> Result:
        if self.state is not Lifecycle.ACTIVE:
            return Result(Code.REFUSED_STATE, f"write refused while {self.state.value}")
        arr = np.asarray(l_ref_mm, dtype=float)
        if arr.shape != (self.spec.M,):
            return Result(
                Code.INVALID, f"l_ref_mm has shape {arr.shape}, expected ({self.spec.M},)"
            )
        if not np.all(np.isfinite(arr)):
            return Result(Code.INVALID, "l_ref_mm holds NaN or inf")
        return self._guard(lambda: self._do_write(arr), "write")

    def advance(self) -> Result:
        """Move the plant on by one control period (a no-op wait for hardware backends)."""
        if self.state is not Lifecycle.ACTIVE:
            return Result(Code.REFUSED_STATE, f"advance refused while {self.state.value}")
        return self._guard(self._do_advance, "advance")

    def set_length_offset(self, number: int, length_mm: float) -> Result:
        """Re-initialise the length origin of muscle ``number`` so it now reads ``length_mm``."""
        if self.state not in (Lifecycle.INACTIVE, Lifecycle.ACTIVE):
            return Result(Code.REFUSED_STATE, f"set_length_offset refused while {self.state.value}")
        if not np.isfinite(length_mm):
            return Result(Code.INVALID, "length_mm is not finite")
        try:
            self.spec.muscle_index(number)
        except KeyError as exc:
            return Result(Code.INVALID, str(exc))
        return self._guard(lambda: self._do_set_length_offset(number, float(length_mm)), "offset")

    @staticmethod
    def _guard(fn: object, op: str) -> Result:
        try:
            out = fn()  # type: ignore[operator]
        except Exception as exc:
            return Result(Code.ERROR, f"{op} failed: {exc}")
        return out if isinstance(out, Result) else OK

    # --- backend hooks ---------------------------------------------------------------------
    def _do_configure(self) -> Result:
        return OK

    def _do_activate(self) -> Result:
        return OK

    def _do_deactivate(self) -> None:
        return None

    def _do_shutdown(self) -> None:
        return None

    @abstractmethod
    def _do_read(self) -> Reading: ...

    @abstractmethod
    def _do_write(self, l_ref_mm: np.ndarray) -> Result | None: ...

    @abstractmethod
    def _do_advance(self) -> Result | None: ...

    @abstractmethod
    def _do_set_length_offset(self, number: int, length_mm: float) -> Result | None: ...
