"""Counters and the worker thread that keeps zenoh callbacks tiny.

A zenoh callback that blocks stalls the whole session (ZENOH_NOTES), so callbacks only decode and
enqueue; a ``Worker`` thread per subscription calls the handler in order. The queue is bounded:
when a consumer falls behind, the oldest item is dropped and counted (``dropped``).
"""

from __future__ import annotations

import collections
import logging
import threading
from collections.abc import Callable
from typing import Any

from bus.profile import Legs, thread_ns

log = logging.getLogger("rmae.runtime")


class Counters:
    """Thread-safe message counters reported on a service's status."""

    def __init__(self, trace_frames: int = 0) -> None:
        self._lock = threading.Lock()
        self.legs = Legs(trace_frames)
        self.msgs_in = 0
        self.msgs_out = 0
        self.rejects: collections.Counter[str] = collections.Counter()
        self.errors: collections.Counter[str] = collections.Counter()
        self.dropped = 0
        self.last_seq: int | None = None

    def count_in(self) -> None:
        with self._lock:
            self.msgs_in += 1

    def count_out(self, n: int = 1) -> None:
        with self._lock:
            self.msgs_out += n

    def reject(self, reason: str) -> int:
        """Count a rejected message; returns how many of this reason so far."""
        with self._lock:
            self.rejects[reason] += 1
            return self.rejects[reason]

    def error(self, where: str) -> None:
        with self._lock:
            self.errors[where] += 1

    def drop(self, n: int = 1) -> None:
        with self._lock:
            self.dropped += n

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return {
                "msgs_in": self.msgs_in,
                "msgs_out": self.msgs_out,
                "rejects": dict(self.rejects),
                "errors": dict(self.errors),
                "dropped": self.dropped,
                "last_seq": self.last_seq,
            }

    @property
    def rejected_total(self) -> int:
        with self._lock:
            return sum(self.rejects.values())


class Worker:
    """One daemon thread calling ``fn(item)`` for queued items, in order.

    With ``thread=False`` it keeps no queue and no thread: the caller's own thread hands each
    item to ``run`` (a ring-channel inbox's reader), with the same booking and error handling."""

    def __init__(
        self,
        name: str,
        fn: Callable[[Any], None],
        counters: Counters,
        capacity: int = 256,
        thread: bool = True,
    ) -> None:
        self.name = name
        self._fn = fn
        self._counters = counters
        self._topic = name.rsplit("/", 1)[-1]
        self._items: collections.deque[Any] = collections.deque()
        self._capacity = capacity
        self._cond = threading.Condition()
        self._stopped = False
        self._busy = False
        self._thread: threading.Thread | None = None
        if thread:
            self._thread = threading.Thread(target=self._loop, name=f"rmae-{name}", daemon=True)
            self._thread.start()

    def put(self, item: Any) -> None:
        """Enqueue without blocking; drops the oldest item when full (without a thread of its
        own, the item is handled at once on the caller's thread)."""
        if self._thread is None:
            if not self._stopped:
                self.run(item)
            return
        with self._cond:
            if self._stopped:
                return
            if len(self._items) >= self._capacity:
                self._items.popleft()
                self._counters.drop()
            self._items.append(item)
            self._cond.notify()

    def _loop(self) -> None:
        while True:
            with self._cond:
                while not self._items and not self._stopped:
                    self._cond.wait()
                if self._stopped:
                    return
                item = self._items.popleft()
                self._busy = True  # under the lock: idle() never sees a popped, unhandled item
            self._handle(item)

    def run(self, item: Any) -> None:
        """Handle one item on this thread: the handler's errors are counted and logged."""
        with self._cond:
            self._busy = True
        self._handle(item)

    def _handle(self, item: Any) -> None:
        legs = self._counters.legs
        legs.stamp(self._topic, "core", item)
        c0 = thread_ns()
        try:
            self._fn(item)
        except Exception:
            self._counters.error(self.name)
            log.exception("handler of %s failed", self.name)
        finally:
            legs.book(f"{self._topic}:handle", thread_ns() - c0)
            legs.stamp(self._topic, "done", item)
            with self._cond:
                self._busy = False
                self._cond.notify_all()

    def idle(self, timeout_s: float = 1.0) -> bool:
        """Wait until the queue is empty and no item is being handled (for tests)."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._items and not self._busy, timeout_s)

    def stop(self, timeout_s: float = 2.0) -> None:
        with self._cond:
            self._stopped = True
            self._items.clear()
            self._cond.notify_all()
        if self._thread is not None and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)
