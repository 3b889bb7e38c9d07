"""Records live bus traffic into an MCAP file (``schemas.recording``), payloads untouched.

Each sample is stored under its key with its zenoh encoding. Its message time is the message's
own ``t_ns`` when the payload decodes as the rmae message its encoding names (plant time for
sensor frames), else the wall clock; the log time is always the wall clock at reception. The
zenoh callback only enqueues; a worker thread decodes and writes.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import zenoh

from bus.worker import Counters, Worker
from schemas.codec import BusDecodeError, decode_any
from schemas.recording import BusRecorder


class BusTap:
    """Subscribes to ``keys`` on ``session`` and appends every sample to ``recorder``."""

    def __init__(
        self,
        session: zenoh.Session,
        recorder: BusRecorder,
        keys: Sequence[str] = ("rmae/**",),
        capacity: int = 10_000,
    ) -> None:
        self.recorder = recorder
        self.counters = Counters()
        self._worker = Worker("tap", self._write, self.counters, capacity)
        self._subs = [session.declare_subscriber(k, self._on_sample) for k in keys]

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._worker.put(
                (
                    str(sample.key_expr),
                    sample.payload.to_bytes(),
                    str(sample.encoding),
                    time.time_ns(),
                )
            )

    def _write(self, item: tuple[str, bytes, str, int]) -> None:
        key, payload, encoding, wall_ns = item
        self.counters.count_in()
        t_ns = wall_ns
        try:
            msg_t = getattr(decode_any(payload, encoding, key=key), "t_ns", None)
            if isinstance(msg_t, int):
                t_ns = msg_t
        except BusDecodeError:
            self.counters.reject("undecodable")  # still recorded, by wall time
        self.recorder.write(key, payload, encoding, t_ns, log_time_ns=wall_ns)
        self.counters.count_out()

    def drain(self, timeout_s: float = 2.0) -> bool:
        """Wait until everything received so far is written."""
        return self._worker.idle(timeout_s)

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()  # type: ignore[no-untyped-call]
        self.drain()
        self._worker.stop()
