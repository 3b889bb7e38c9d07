"""The thin half of the one core/shell contract: a service's pure core bound to keys.

Every service (and the gateway) is a ``CoreService``: it builds its core from the robot spec and
says which keys feed which core method and where the core's answers go:

    class EstimatorService(CoreService[EstimatorSettings, EstimatorCore]):
        name = "estimator"
        settings_class = EstimatorSettings
        follows = ("model", "rupture")          # latched keys handed to core.on_model/on_rupture

        def build_core(self, spec: RobotSpec) -> EstimatorCore:
            return EstimatorCore(spec, method=self.settings.method)

        def bind(self) -> None:
            self.output(keys.estimate(self.robot), Estimate)
            self.feed(keys.sensors(self.robot), SensorFrame, "on_frame", capacity=8)

A core method runs under the shell's one lock, on the subscription's worker thread; what it
returns (nothing, a message, a list of messages) is sent outside the lock, each by its type:
published on the key ``output`` bound it to, or sent as a request to the service ``call`` bound
it to, with the reply handed back to the core. Models arrive decoded and checked against the
robot (``bus.model_codec``); the core's version guard (``bus.core.ServiceCore``) decides what is
taken, and the status reports the versions the core took.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any, ClassVar, Generic, Literal, TypeVar

from bus.calls import RequestError
from bus.core import Answer, ServiceCore, answers
from bus.model_codec import ModelRejectedError, decode_model
from bus.service import ServiceBase
from bus.settings import ServiceSettings
from schemas import keys
from schemas._base import BusMessage
from schemas.messages import ModelUpdate, Reply, ReplyCode, RuptureState
from schemas.robot import RobotSpec

log = logging.getLogger("rmae.shell")
S = TypeVar("S", bound=ServiceSettings)
C = TypeVar("C", bound=ServiceCore)
M = TypeVar("M", bound=BusMessage)
Route = Callable[[BusMessage], None]


class CoreService(ServiceBase[S], Generic[S, C]):
    """A bus process around one pure core. Override ``build_core`` and ``bind``."""

    follows: ClassVar[tuple[Literal["model", "rupture"], ...]] = ()

    def __init__(self, settings: S, **kw: Any) -> None:
        super().__init__(settings, **kw)
        self.lock = threading.RLock()
        self.core: C | None = None
        self._routes: dict[type[BusMessage], Route] = {}

    # ------------------------------------------------------------------ what a service says
    def build_core(self, spec: RobotSpec) -> C:
        raise NotImplementedError

    def bind(self) -> None:
        """Declare outputs, calls, feeds and served operations (the core exists)."""

    # ------------------------------------------------------------------ the binding
    def setup(self) -> None:
        spec = self.wait_for_spec() if self.spec_from_bus else self.spec
        assert spec is not None, "a service that does not take the spec from the bus sets it"
        self.core = self.build_core(spec)
        self.bind()
        if "model" in self.follows:
            self.subscribe_latched(keys.model(self.robot), ModelUpdate, self._model_in)
        if "rupture" in self.follows:
            self.subscribe_latched(keys.rupture(self.robot), RuptureState, self._rupture_in)

    def output(self, key: str, cls: type[BusMessage], latched: bool = False) -> None:
        """The core's messages of ``cls`` are published on ``key`` (latched: late joiners too)."""
        out = self.latched(key, cls) if latched else self.publisher(key, cls)
        self._routes[cls] = out.put

    def call(self, cls: type[BusMessage], service: str, op: str, reply_to: str) -> None:
        """The core's messages of ``cls`` are requests to ``svc/<service>/<op>``; the reply (or a
        failed ``Reply`` when none came) goes to ``core.<reply_to>(request, reply)``."""

        def send(msg: BusMessage) -> None:
            try:
                reply = self.request(service, op, msg, Reply)
            except Exception as exc:  # no (valid) reply: the core hears it as a failure
                self.counters.error(f"call:{op}")
                log.error("%s: %s/%s failed: %s", self.name, service, op, exc)
                reply = Reply(ok=False, error=f"{type(exc).__name__}: {exc}")
            self.emit(self.with_core(reply_to, msg, reply))

        self._routes[cls] = send

    def feed(
        self, key: str, cls: type[M], method: str, capacity: int = 256, latched: bool = False
    ) -> Any:
        """Messages on ``key`` go to ``core.<method>``; its answer is emitted."""

        def handle(msg: M) -> None:
            self.emit(self.with_core(method, msg))

        if latched:
            return self.subscribe_latched(key, cls, handle)
        return self.subscribe(key, cls, handle, capacity)

    def adopt_kept(
        self, op: str, req: BusMessage, cls: type[M], method: str, wait_s: float
    ) -> bool:
        """Ask the model-store for what it kept for this process (``svc/model_store/<op>``) until
        it answers, says it has none, or ``wait_s`` passes; an answer goes to ``core.<method>``.
        False when no answer came (the time passed, or the process is stopping)."""
        end = time.monotonic() + wait_s
        while not self.stop_event.is_set() and time.monotonic() < end:
            try:
                kept = self.request("model_store", op, req, cls, 1.0)
            except RequestError as exc:
                if exc.code is ReplyCode.NOT_FOUND:
                    return True
                time.sleep(0.2)
                continue
            self.with_core(method, kept)
            return True
        return False

    def answer(self, op: str, cls: type[M], method: str) -> None:
        """Requests on ``svc/<name>/<op>`` go to ``core.<method>``, which returns the reply
        first and then any messages to send."""

        def handle(req: M) -> BusMessage:
            reply, *rest = answers(self.with_core(method, req))
            self.emit(rest)
            return reply

        self.serve(op, cls, handle)

    # ------------------------------------------------------------------ running the core
    def with_core(self, method: str, *args: Any) -> Any:
        """``core.<method>(*args)`` under the lock."""
        with self.lock:
            if self.core is None:
                raise RuntimeError(f"{self.name}: {method} before setup built the core")
            return getattr(self.core, method)(*args)

    def emit(self, answer: Answer) -> None:
        """Send each message of a core's answer by its type's route."""
        for msg in answers(answer):
            route = self._routes.get(type(msg))
            if route is None:
                raise TypeError(f"{self.name}: no output bound for {type(msg).__name__}")
            route(msg)

    def _model_in(self, update: ModelUpdate) -> None:
        spec = self.wait_for_spec()
        try:
            model = decode_model(update, spec)
        except ModelRejectedError as exc:
            self.counters.reject("model:mismatch")
            log.warning("%s: %s", self.name, exc)
            return
        self.with_core("on_model", model)

    def _rupture_in(self, state: RuptureState) -> None:
        if self.with_core("on_rupture", state):
            log.info("%s: rupture state v%d: r=%s", self.name, state.version, state.r)

    def versions(self) -> tuple[int | None, int | None]:
        core = self.core
        return (None, None) if core is None else (core.model_version, core.rupture_version)

    def status_detail(self) -> dict[str, Any]:
        return {} if self.core is None else self.core.detail()
