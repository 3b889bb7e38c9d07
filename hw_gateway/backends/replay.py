"""The replay backend: a recording (MCAP from ``rmae record`` or ``rmae sim run``) as the plant.

Every ``rmae/<robot>/sensors`` frame of the recording, in plant-time order, becomes one reading;
``advance`` moves to the next recorded frame, so the gateway publishes the log frame by frame and
every service downstream runs on it as on a live robot. Plant time is the recorded plant time.

How it meets the Plant contract: a log cannot be steered. ``write`` checks a command exactly as
every backend does (lifecycle, shape, NaN) and, when it passes, records it in ``commands`` with
the plant time it answered; it is never acted on, so the readings stay the log's. Length-origin
re-initialisation is kept on the gateway side (the recorded lengths plus an offset), as the ros2
backend does. There are no sim controls: a rupture is whatever the log holds.

Pacing: with ``rate_factor`` set, ``advance`` waits until the wall clock has caught up with the
recorded plant time divided by the factor (1.0: real time, 4.0: four times faster); it never
waits when behind, and more than ``MAX_LAG_S`` behind it starts pacing again from now.
``rate_factor: null`` does not wait at all, which is what a lock-step gateway wants (it then
advances as soon as the authority answered each frame, or its step timeout passed). A gateway in
real-time mode also paces itself at ``rate_hz`` (one period by default): for a factor above 1 set
``rate_hz`` to ``rate_factor / period_s``, or run the gateway lock-step.

At the end of the recording the plant holds its last frame and ``advance`` answers
``Code.ERROR`` ("end of recording"), unless ``loop`` starts it over (plant time then keeps
running, shifted by the recording's length, so it never goes back).

Running services on a log: start the gateway with this backend and the services beside it, e.g.
``RMAE_GATEWAY_BACKEND='{"kind": "replay", "path": "run.mcap", "rate_factor": null}'
RMAE_LOCKSTEP=true python -m hw_gateway``. With no controller answering, a lock-step gateway
waits ``step_timeout_s`` per frame; real time with a ``rate_factor`` needs no answers.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hw_gateway.contract import OK, Code, Plant, Reading, Result
from schemas import keys
from schemas.codec import BusDecodeError
from schemas.messages import SensorFrame
from schemas.recording import BusReader
from schemas.robot import RobotSpec

END_OF_RECORDING = "end of recording"
KEPT_COMMANDS = 100_000  # the newest commands kept for inspection; ``n_commands`` counts them all
MAX_LAG_S = 0.25  # further behind than this, pacing starts again from now


class ReplayError(ValueError):
    """A recording that cannot be replayed for this robot (missing, empty, unreadable frames)."""


class ReplayConfig(BaseModel):
    """Configuration of the replay backend."""

    model_config = ConfigDict(extra="forbid")
    kind: Literal["replay"] = "replay"
    path: Path = Field(description="the MCAP recording to play")
    rate_factor: float | None = Field(
        1.0, gt=0.0, description="plant seconds per wall second; None: no waiting (lock-step)"
    )
    start_s: float = Field(0.0, ge=0.0, description="skip frames before this recorded time [s]")
    end_s: float | None = Field(None, gt=0.0, description="stop at this recorded time [s]")
    loop: bool = Field(False, description="start over at the end instead of holding")

    def build(self, spec: RobotSpec) -> ReplayPlant:
        return ReplayPlant(spec, self)


@dataclass(frozen=True)
class RecordedCommand:
    """A command the replay accepted but could not act on."""

    t_ns: int  # plant time of the reading it answered
    l_ref_mm: np.ndarray


def load_frames(path: Path, spec: RobotSpec) -> list[SensorFrame]:
    """The robot's sensor frames of a recording in plant-time order (one per seq)."""
    if not path.is_file():
        raise ReplayError(f"recording {path} does not exist")
    reader = BusReader(path)
    by_seq: dict[tuple[int, int], SensorFrame] = {}
    try:
        for _, msg in reader.messages(keys.sensors(spec.name), spec):
            assert isinstance(msg, SensorFrame)
            by_seq.setdefault((msg.t_ns, msg.seq), msg)  # a frame recorded twice plays once
    except BusDecodeError as exc:
        raise ReplayError(f"{path}: a sensor frame does not decode: {exc}") from None
    if not by_seq:
        raise ReplayError(f"{path} holds no {keys.sensors(spec.name)} frames")
    return [by_seq[k] for k in sorted(by_seq)]


class ReplayPlant(Plant):
    """Recorded frames behind the Plant contract: commands recorded, never acted on."""

    def __init__(self, spec: RobotSpec, config: ReplayConfig) -> None:
        super().__init__(spec)
        self.config = config
        self.frames: list[SensorFrame] = []
        self.commands: deque[RecordedCommand] = deque(maxlen=KEPT_COMMANDS)
        self.n_commands = 0
        self.index = 0
        self.laps = 0
        self._offset_mm = np.zeros(spec.M)
        self._wall0: float | None = None
        self._t0_ns = 0

    @property
    def finished(self) -> bool:
        return not self.config.loop and self.index >= len(self.frames) - 1

    def _do_configure(self) -> Result:
        c = self.config
        try:
            frames = load_frames(c.path, self.spec)
        except ReplayError as exc:
            return Result(Code.ERROR, str(exc))
        t_first = frames[0].t_ns
        end_ns = None if c.end_s is None else t_first + round(c.end_s * 1e9)
        start_ns = t_first + round(c.start_s * 1e9)
        self.frames = [
            f for f in frames if f.t_ns >= start_ns and (end_ns is None or f.t_ns < end_ns)
        ]
        if not self.frames:
            return Result(Code.ERROR, f"no frame between {c.start_s} s and {c.end_s} s")
        self.index, self.laps = 0, 0
        return OK

    def _do_activate(self) -> Result:
        self._wall0, self._t0_ns = None, self._plant_t_ns()
        return OK

    def _plant_t_ns(self) -> int:
        frame = self.frames[self.index]
        lap_ns = self.frames[-1].t_ns - self.frames[0].t_ns + round(self.period_s * 1e9)
        return int(frame.t_ns + self.laps * lap_ns)

    def _do_read(self) -> Reading:
        f = self.frames[self.index]
        theta = None if f.theta_rad is None else np.asarray(f.theta_rad, dtype=float)
        length = np.asarray(f.length_mm, dtype=float) + self._offset_mm
        return Reading(self._plant_t_ns(), theta, np.asarray(f.tension_n, dtype=float), length)

    def _do_write(self, l_ref_mm: np.ndarray) -> None:
        self.commands.append(RecordedCommand(self._plant_t_ns(), l_ref_mm - self._offset_mm))
        self.n_commands += 1

    def _do_advance(self) -> Result:
        if self.index + 1 < len(self.frames):
            self.index += 1
        elif self.config.loop:
            self.index, self.laps = 0, self.laps + 1
        else:
            return Result(Code.ERROR, END_OF_RECORDING)
        self._pace()
        return OK

    def _pace(self) -> None:
        """Wait until the wall clock reaches this frame's time at ``rate_factor``."""
        factor = self.config.rate_factor
        if factor is None:
            return
        now = time.monotonic()
        if self._wall0 is None:
            self._wall0 = now
            self._t0_ns = self._plant_t_ns()
            return
        due = self._wall0 + (self._plant_t_ns() - self._t0_ns) * 1e-9 / factor
        if due > now:
            time.sleep(due - now)
        elif now - due > MAX_LAG_S:
            # a long stall (a slow start, a paused process) is not made up in a burst
            self._wall0, self._t0_ns = now, self._plant_t_ns()

    def _do_set_length_offset(self, number: int, length_mm: float) -> None:
        i = self.spec.muscle_index(number)
        recorded = float(self.frames[self.index].length_mm[i])
        self._offset_mm[i] = length_mm - recorded
