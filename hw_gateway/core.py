"""The gateway's loop logic, free of the bus: plant + arbiter → sensor frames, applied commands.

``GatewayCore`` owns plant time and the frame sequence. The zenoh shell (hw_gateway.service) feeds
it decoded commands and requests from its callbacks and calls ``step`` from its loop; everything
here is guarded by one lock so callbacks and the loop never interleave half-way.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from bus.core import ServiceCore
from hw_gateway.contract import Plant, Reading, Result, SimControls
from hw_gateway.safety import Arbiter, Decision
from hw_gateway.truth import TruthMonitor, twin_of
from robot.frames import sensor_frame
from schemas.messages import LengthCommand, SensorFrame
from schemas.robot import RobotSpec

log = logging.getLogger("hw_gateway.core")


class GatewayStartError(RuntimeError):
    """The plant refused to configure or activate."""


@dataclass
class GatewayCore(ServiceCore):
    """One plant behind arbitration. Frames carry what the robot measures, nothing more."""

    spec: RobotSpec
    plant: Plant
    arbiter: Arbiter
    source: Literal["sim", "hw", "replay"] = "sim"
    seq: int = -1
    reading: Reading | None = None
    answered_seq: int = -1  # the latest frame seq an applied authority command answered
    frames: int = 0
    errors: Counter[str] = field(default_factory=Counter)
    offsets_mm: dict[int, float] = field(default_factory=dict)
    lock: threading.RLock = field(default_factory=threading.RLock)
    truth: TruthMonitor | None = None  # the twin's true state against the limits (sim only)
    # this gateway run's start (wall clock) on every frame: a restarted gateway's seq starts
    # over, and receivers tell its frames from stale or replayed ones of an earlier run by it
    epoch_ns: int = field(default_factory=time.time_ns)

    def start(self) -> None:
        for step in (self.plant.configure, self.plant.activate):
            res = step()
            if not res.ok:
                raise GatewayStartError(f"plant {step.__name__}: {res.code.value}: {res.reason}")
        self._read()

    def stop(self) -> None:
        with self.lock:
            self.plant.shutdown()

    @property
    def t_s(self) -> float:
        return 0.0 if self.reading is None else self.reading.t_ns * 1e-9

    # --- the loop ------------------------------------------------------------------------------
    def frame(self) -> SensorFrame:
        """The next sensor frame from the latest reading (increments seq)."""
        with self.lock:
            r = self.reading
            assert r is not None, "start() first"
            self.seq += 1
            self.frames += 1
            return sensor_frame(
                self.spec.name,
                self.seq,
                r.t_ns,
                r.theta_rad,
                r.tension_n,
                r.length_mm,
                self.source,
                self.epoch_ns,
            )

    def step(self) -> None:
        """Advance one control period (holding posture if the watchdog says so) and read."""
        with self.lock:
            assert self.reading is not None
            held = self.arbiter.hold_command(self.reading.length_mm, self.t_s)
            if held is not None:
                self._count(self.plant.write(held), "hold_write")
            self._count(self.plant.advance(), "advance")
            self._read()
            self._check_truth()

    def _check_truth(self) -> None:
        twin = twin_of(self.plant)
        if twin is None:
            return
        if self.truth is None:
            self.truth = TruthMonitor(self.arbiter.limits, self.arbiter.period_s)
        self.truth.check(np.asarray(twin.l_ref_mm), np.asarray(twin.true_tensions_n()))

    def on_command(self, cmd: LengthCommand) -> Decision:
        with self.lock:
            assert self.reading is not None
            active = self.plant.state.value == "active"
            d = self.arbiter.submit(
                cmd.source,
                cmd.l_ref_mm,
                self.reading.length_mm,
                self.t_s,
                active=active,
                frames=(cmd.answers_seq, self.seq),
            )
            if d.applied:
                assert d.l_ref_mm is not None
                self._count(self.plant.write(d.l_ref_mm), "write")
                if cmd.answers_seq == self.seq:
                    self.answered_seq = cmd.answers_seq
            return d

    def answered(self) -> bool:
        return self.answered_seq >= self.seq

    # --- requests ------------------------------------------------------------------------------
    def take_authority(self, source: str, take: bool) -> tuple[bool, str]:
        with self.lock:
            a = self.arbiter.authority
            ok = a.take(source) if take else a.release(source)
            if ok and take:
                # the new holder answers from its first frame; keep holding the last command
                self.arbiter.watchdog.feed(self.t_s)
            log.info(
                "authority %s by %s: %s (holder %s)",
                "take" if take else "release",
                source,
                "ok" if ok else "refused",
                a.holder,
            )
            return ok, a.holder

    def holder_left(self, source: str) -> bool:
        """``source`` left the bus (its liveliness token is gone): it can hold no authority."""
        with self.lock:
            return self.arbiter.release_lost(source, self.t_s)

    def set_offset(self, number: int, l_mm: float) -> Result:
        with self.lock:
            res = self.plant.set_length_offset(number, l_mm)
            if res.ok:
                if self.truth is not None:
                    self.truth.forget_last()
                self.offsets_mm[number] = l_mm
                self._read()
                # the commanded length of that muscle moves with its new origin
                last = self.arbiter.last_applied_mm
                if last is not None and self.reading is not None:
                    i = self.spec.muscle_index(number)
                    last[i] = self.reading.length_mm[i]
            return res

    def sim_controls(self) -> SimControls | None:
        return self.plant if isinstance(self.plant, SimControls) else None

    def status(self) -> dict[str, object]:
        with self.lock:
            return {
                **self.arbiter.status(),
                "plant_state": self.plant.state.value,
                "frames": self.frames,
                "t_s": round(self.t_s, 6),
                "answered_seq": self.answered_seq,
                "plant_errors": dict(self.errors),
                "offsets_mm": {str(k): v for k, v in self.offsets_mm.items()},
                "truth": None if self.truth is None else self.truth.status(),
            }

    # --- internals -----------------------------------------------------------------------------
    def _read(self) -> None:
        rr = self.plant.read()
        if rr.result.ok and rr.reading is not None:
            r = rr.reading
            if np.all(np.isfinite(r.tension_n)) and np.all(np.isfinite(r.length_mm)):
                self.reading = r
                return
            self.errors["non_finite_reading"] += 1
            return
        self._count(rr.result, "read")

    def _count(self, res: Result, op: str) -> None:
        if not res.ok:
            self.errors[f"{op}:{res.code.value}"] += 1
            log.warning("plant %s: %s: %s", op, res.code.value, res.reason)
