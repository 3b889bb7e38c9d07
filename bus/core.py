"""The pure half of the one core/shell contract: a service's core, messages in, messages out.

A core knows nothing of zenoh. Its shell (``bus.shell.CoreService``) hands it the latched model
and rupture state and the messages of its subscriptions, and publishes (or sends as requests)
the messages the core answers with. The stale-version guard of the latched keys lives here, once:

    @dataclass
    class EstimatorCore(ServiceCore):
        spec: RobotSpec

        def apply_model(self, model: RmaeModel) -> None:        # only newer versions get here
            ...

        def apply_rupture(self, old: RuptureState | None, new: RuptureState) -> None:
            ...

        def on_frame(self, frame: SensorFrame) -> Estimate | None:
            ...

``on_model``/``on_rupture`` answer whether the value was taken; an older or equal version is
counted under ``ignored["stale_model"]``/``ignored["stale_rupture"]`` and changes nothing. The
experiments drive the same cores in-process, which keeps them pure.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from schemas._base import BusMessage
from schemas.messages import RuptureState


class Versioned(Protocol):
    """A latched value with a version that only grows (an ``RmaeModel``, a ``ModelUpdate``)."""

    version: int


Answer = BusMessage | Sequence[BusMessage] | None


def answers(answer: Answer | bool) -> list[BusMessage]:
    """A core method's answer as a list: nothing, one message, or several in order. A bool (a
    latched value taken or not) sends nothing."""
    if answer is None or isinstance(answer, bool):
        return []
    if isinstance(answer, BusMessage):
        return [answer]
    return list(answer)


@dataclass(kw_only=True)
class ServiceCore:
    """Base of every service's core: the latched versions it took, and what it ignored."""

    model_version: int | None = None
    rupture: RuptureState | None = None
    ignored: Counter[str] = field(default_factory=Counter)

    @property
    def rupture_version(self) -> int | None:
        return None if self.rupture is None else self.rupture.version

    # ------------------------------------------------------------------ the version guard
    def on_model(self, model: Any) -> bool:
        """Take ``model`` if it is newer than the last one taken; True if taken."""
        version = int(model.version)
        if self.model_version is not None and version <= self.model_version:
            self.ignored["stale_model"] += 1
            return False
        self.apply_model(model)
        self.model_version = version
        return True

    def on_rupture(self, state: RuptureState) -> bool:
        """Take ``state`` if it is newer than the last one taken; True if taken."""
        if self.rupture is not None and state.version <= self.rupture.version:
            self.ignored["stale_rupture"] += 1
            return False
        old, self.rupture = self.rupture, state
        self.apply_rupture(old, state)
        return True

    # ------------------------------------------------------------------ hooks
    def apply_model(self, model: Any) -> None:
        """A newer model (override in cores that follow the model)."""

    def apply_rupture(self, old: RuptureState | None, new: RuptureState) -> None:
        """A newer rupture state; ``old`` is the one before (None: none yet)."""

    def detail(self) -> dict[str, Any]:
        """The core's part of the service status."""
        return dict(self.ignored)
