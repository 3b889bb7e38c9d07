"""Hostile commands from an allowed controller identity: the gateway's limits must hold.

With the real controller stopped, a client holding the controller's credentials answers every
sensor frame (so the lock-step gateway takes each command at once) with, in blocks of 60
frames: lengths far out of range (the top of what the schema admits), maximal rate flips (top
and bottom of that band on alternate frames), and tension-seeking lengths (each muscle 400 mm
shorter than it reads, as far as the schema admits). The probe checks range, rate and maximum
tension on every frame of the twin meanwhile (``probe.Limits``).
"""

from __future__ import annotations

import threading
import time
from typing import Any

import zenoh

from schemas import keys
from schemas._base import command_band_mm
from schemas.codec import decode, encode, encoding_for
from schemas.messages import LengthCommand, SensorFrame
from schemas.robot import RobotSpec

PATTERNS = ("out_of_range", "rate_flips", "tension_seeking")
BLOCK = 60


def hostile_lengths(spec: RobotSpec, frame: SensorFrame, k: int) -> list[float]:
    lo, hi = command_band_mm(spec)
    lo, hi = lo + 1.0, hi - 1.0  # inside the band: the gateway, not the decoder, must act
    pattern = PATTERNS[(k // BLOCK) % len(PATTERNS)]
    if pattern == "out_of_range":
        return [hi] * spec.M
    if pattern == "rate_flips":
        return [hi if k % 2 else lo] * spec.M
    return [max(lo, x - 400.0) for x in frame.length_mm]


def run_hostile(session: zenoh.Session, spec: RobotSpec, seconds: float) -> dict[str, Any]:
    """Answer every frame for ``seconds`` of wall time; returns the commands sent."""
    key_s, key_c = keys.sensors(spec.name), keys.command(spec.name)
    pub = session.declare_publisher(key_c, encoding=zenoh.Encoding(encoding_for(LengthCommand)))
    sent = [0]
    lock = threading.Lock()

    def on_frame(sample: zenoh.Sample) -> None:
        frame = decode(sample.payload.to_bytes(), SensorFrame, key=key_s)
        with lock:
            k = sent[0]
            sent[0] += 1
        lengths = hostile_lengths(spec, frame, k)
        cmd = LengthCommand(seq=k + 1, answers_seq=frame.seq, t_ns=frame.t_ns,
                            l_ref_mm=lengths, source="controller")  # fmt: skip
        pub.put(encode(cmd))

    sub = session.declare_subscriber(key_s, on_frame)
    try:
        time.sleep(seconds)
    finally:
        sub.undeclare()  # type: ignore[no-untyped-call]
        pub.undeclare()  # type: ignore[no-untyped-call]
    return {"commands": sent[0], "patterns": list(PATTERNS), "block_frames": BLOCK}
