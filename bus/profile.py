"""Where a process's CPU goes, by leg, and an optional timeline of the frames it handled.

Every checked endpoint books the CPU time of its own thread (``time.thread_time_ns``) under a
leg named ``<topic>:<leg>``:

- ``receive``: the zenoh callback around the decode (payload copy, the hand-over to a worker);
- ``decode``: the codec's decode and the robot checks;
- ``handle``: the worker's call of the handler, the core's work and its sends included;
- ``send``: encode and put of an outgoing message (booked under the outgoing topic).

A handler's core time is its ``handle`` less the sends it made. What a process's CPU shows beyond
the legs is zenoh's own threads and the process's housekeeping (status, liveliness, GC).

With ``trace_frames`` > 0 (``RMAE_TRACE_FRAMES``) the endpoints also keep the last that many stamps
``(topic, leg, frame, t_ns)`` on the system-wide monotonic clock, where ``frame`` is a sensor
frame's ``seq`` or a reply's ``answers_seq``: the bench's profile joins them across processes into
one timeline per frame. Both are reported in the status, under ``detail["profile"]``.
"""

from __future__ import annotations

import collections
import threading
import time
from typing import Any

thread_ns = time.thread_time_ns
wall_ns = time.monotonic_ns


def frame_of(msg: object) -> int | None:
    """The sensor frame a message belongs to: its ``answers_seq``, else a frame's ``seq``."""
    answers = getattr(msg, "answers_seq", None)
    if isinstance(answers, int):
        return answers
    seq = getattr(msg, "seq", None)
    return seq if isinstance(seq, int) and type(msg).__name__ == "SensorFrame" else None


class Legs:
    """Thread-safe CPU booking per leg, and the bounded stamp timeline."""

    def __init__(self, trace_frames: int = 0) -> None:
        self._lock = threading.Lock()
        self._cpu: collections.defaultdict[str, list[int]] = collections.defaultdict(lambda: [0, 0])
        self.tracing = trace_frames > 0
        self._stamps: collections.deque[tuple[str, str, int, int]] = collections.deque(
            maxlen=max(trace_frames, 1)
        )

    def book(self, leg: str, cpu_ns: int) -> None:
        with self._lock:
            entry = self._cpu[leg]
            entry[0] += cpu_ns
            entry[1] += 1

    def stamp(self, topic: str, leg: str, msg: object, t_ns: int | None = None) -> None:
        """One timeline stamp (now, or at ``t_ns``), when tracing and ``msg`` has a frame."""
        if not self.tracing:
            return
        frame = frame_of(msg)
        if frame is not None:
            self._stamps.append((topic, leg, frame, wall_ns() if t_ns is None else t_ns))

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            cpu = {k: {"cpu_ms": v[0] * 1e-6, "n": v[1]} for k, v in self._cpu.items()}
            stamps = [list(s) for s in self._stamps] if self.tracing else []
        return {"legs": cpu, "stamps": stamps}
