"""Subscriptions held only while an activity needs them, and the wait for their first messages.

The verifier follows sensor frames and commands only during a pull test: a key nobody subscribes
to costs a process nothing per message. ``Watch`` subscribes its feeds on ``start`` (clearing
what it saw), waits for a fresh message per feed, and undeclares them on ``stop``; both are safe
from any thread, the feeds' own handlers included.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from bus.endpoints import Inbox
from bus.service import ServiceBase
from schemas._base import BusMessage


@dataclass(frozen=True)
class Feed:
    key: str
    cls: type[BusMessage]
    handler: Callable[[Any], None]
    capacity: int = 8
    fresh: Callable[[Any], bool] = lambda _msg: True  # which messages count as fresh


class Watch:
    def __init__(self, service: ServiceBase[Any], feeds: list[Feed]) -> None:
        self._service, self._feeds = service, feeds
        self._lock = threading.Lock()
        self._inboxes: list[Inbox[Any]] = []
        self._fresh = [threading.Event() for _ in feeds]

    @property
    def watching(self) -> list[str]:
        """The topics subscribed now."""
        return [inbox.key.rsplit("/", 1)[-1] for inbox in list(self._inboxes)]

    def start(self) -> None:
        """Subscribe (if not yet) and forget what was seen: the next messages are fresh."""
        with self._lock:
            for ev in self._fresh:
                ev.clear()
            if self._inboxes:
                return
            self._inboxes = [
                self._service.subscribe(f.key, f.cls, self._wrap(k, f), f.capacity)
                for k, f in enumerate(self._feeds)
            ]

    def _wrap(self, k: int, feed: Feed) -> Callable[[Any], None]:
        def handle(msg: Any) -> None:
            feed.handler(msg)
            if feed.fresh(msg):
                self._fresh[k].set()

        return handle

    def wait_fresh(self, k: int, deadline: float) -> bool:
        """Until feed ``k`` had a fresh message, or the monotonic ``deadline``."""
        return self._fresh[k].wait(max(0.0, deadline - time.monotonic()))

    def stop(self) -> None:
        """Undeclare the feeds (their queued messages are dropped)."""
        with self._lock:
            inboxes, self._inboxes = self._inboxes, []
        for inbox in inboxes:
            self._service.unsubscribe(inbox)
