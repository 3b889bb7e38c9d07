"""The thin shell between a service's zenoh callbacks and its pure core.

Estimator, detector and controller hand every latched model, rupture state and sensor frame to
their core under one lock, and publish what the core answers a frame with; this mixin is that
hand-off, written once.
"""

from __future__ import annotations

import threading
from typing import Any


class CoreShell:
    """Mixin for a ``ServiceBase`` with ``self.core`` (built in setup) and ``self.out``."""

    core: Any
    out: Any
    lock: threading.Lock

    def _with_core(self, method: str, msg: Any) -> Any:
        with self.lock:
            if self.core is None:
                raise RuntimeError(f"{type(self).__name__}: {method} before setup built the core")
            return getattr(self.core, method)(msg)

    def on_model(self, model: Any) -> None:
        self._with_core("on_model", model)

    def on_rupture(self, state: Any) -> Any:
        return self._with_core("on_rupture", state)

    def on_frame(self, frame: Any) -> None:
        answer = self._with_core("on_frame", frame)
        if answer is not None:
            self.out.put(answer)
