"""Prefixed, optionally coloured output of many processes on one stream, a line at a time."""

from __future__ import annotations

import os
import threading
from typing import IO

_COLORS = ["36", "32", "33", "35", "34", "96", "92", "93", "95", "94"]
_RESET = "\033[0m"


class LogSink:
    """``name | line`` for each line; the launcher's own notes and errors stand out."""

    def __init__(self, stream: IO[str], color: bool | None = None) -> None:
        self._stream = stream
        if color is None:
            color = stream.isatty() and "NO_COLOR" not in os.environ
        self._color = color
        self._lock = threading.Lock()
        self._codes: dict[str, str] = {}
        self._width = 12

    def _code(self, name: str) -> str:
        if name not in self._codes:
            self._codes[name] = _COLORS[len(self._codes) % len(_COLORS)]
            self._width = max(self._width, len(name))
        return self._codes[name]

    def _emit(self, text: str) -> None:
        with self._lock:
            try:
                self._stream.write(text + "\n")
                self._stream.flush()
            except (ValueError, OSError):
                pass  # the stream closed under us (interpreter shutdown)

    def write(self, name: str, line: str) -> None:
        code = self._code(name)
        prefix = f"{name:<{self._width}} |"
        if self._color:
            prefix = f"\033[{code}m{prefix}{_RESET}"
        self._emit(f"{prefix} {line}")

    def note(self, text: str) -> None:
        self._emit(f"{'launcher':<{self._width}} | {text}")

    def error(self, text: str) -> None:
        head = f"{'launcher':<{self._width}} | ERROR"
        if self._color:
            head = f"\033[1;31m{head}{_RESET}"
        self._emit(f"{head} {text}")
