"""The skeleton every bus process shares: session, liveliness, status, checked I/O, shutdown.

    class Probe(ServiceBase[ProbeSettings]):
        name = "probe"
        settings_class = ProbeSettings

        def setup(self) -> None:
            self.out = self.publisher(keys.command(self.robot), LengthCommand)
            self.subscribe(keys.sensors(self.robot), SensorFrame, self.on_frame)

    sys.exit(Probe.main())   # settings from file/env; SIGTERM/SIGINT stop it cleanly

A service with a pure core uses ``bus.shell.CoreService`` on top of this.

``open()`` opens the session, declares ``rmae/<robot>/alive/<service>`` and the status queryable
``rmae/<robot>/svc/<service>/status``, follows the latched robot spec (``spec_from_bus``), then
calls ``setup()``. Handlers run on worker threads, never in zenoh callbacks.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any, ClassVar, Generic, Self, TypeVar

import zenoh

from bus.calls import (
    RequestError,
    StopRequested,
    install_stop_signals,
    open_session,
    plain,
    request,
)
from bus.endpoints import (
    Checked,
    Inbox,
    Latched,
    LatchedInbox,
    Outbox,
    reply_with,
)
from bus.settings import ServiceSettings
from bus.worker import Counters, Worker
from bus.zconfig import config_from_settings
from schemas import keys
from schemas._base import BusMessage
from schemas.messages import LatchedSpec, Reply, ReplyCode, Status
from schemas.robot import RobotSpec

log = logging.getLogger("rmae.runtime")
M = TypeVar("M", bound=BusMessage)
R = TypeVar("R", bound=BusMessage)
S = TypeVar("S", bound=ServiceSettings)


class ServiceBase(Generic[S]):
    """Base of a bus process. Override ``setup``/``teardown``/``status_detail``."""

    name: ClassVar[str] = "service"
    settings_class: ClassVar[type[ServiceSettings]] = ServiceSettings
    spec_from_bus: ClassVar[bool] = True

    def __init__(self, settings: S, *, zenoh_overrides: dict[str, Any] | None = None):
        self.settings: S = settings
        self.robot = keys.check_chunk(settings.robot, "robot")
        keys.check_chunk(self.name, "service")
        self.counters = Counters(trace_frames=settings.trace_frames)
        self.stop_event = threading.Event()
        self.spec: RobotSpec | None = None
        self.session: zenoh.Session | None = None
        self._zenoh_overrides = zenoh_overrides or {}
        self._closables: list[Any] = []
        self._closables_lock = threading.Lock()  # subscriptions come and go on worker threads
        self._spec_inbox: LatchedInbox[LatchedSpec] | None = None

    # ------------------------------------------------------------------ lifecycle
    def setup(self) -> None:
        """Declare subscriptions, publishers and services (session is open)."""

    def teardown(self) -> None:
        """Release what ``setup`` acquired beyond bus endpoints (those close by themselves)."""

    def status_detail(self) -> dict[str, Any]:
        """Service-specific fields of the status reply (progress, mode, ...)."""
        return {}

    def versions(self) -> tuple[int | None, int | None]:
        """(model, rupture-state) versions this process has taken, for its status."""
        return None, None

    def _open_session(self) -> zenoh.Session | None:
        conf = config_from_settings(self.settings, self._zenoh_overrides)
        return open_session(
            conf, self.stop_event, f"{self.name}: router at {self.settings.zenoh_connect}"
        )

    def open(self) -> Self:
        """Open the session and declare everything; returns with ``session`` None only if
        ``stop()`` came while waiting for the router."""
        self.session = self._open_session()
        if self.session is None:
            return self
        try:
            self._track(self.session.liveliness().declare_token(keys.alive(self.robot, self.name)))
            # answered on a worker: status_detail may wait for a lock a handler holds
            status_worker = self._track(
                Worker(f"{self.name}/status", self._on_status, self.counters)
            )
            self._track(
                self.session.declare_queryable(
                    keys.status(self.robot, self.name), status_worker.put, complete=True
                )
            )
            if self.spec_from_bus:
                self._spec_inbox = self.subscribe_latched(
                    keys.spec(self.robot), LatchedSpec, self._on_spec
                )
            self.setup()
        except BaseException:
            self.close()
            raise
        log.info("%s up on robot %s", self.name, self.robot)
        return self

    def close(self) -> None:
        """Undeclare everything and close the session. Idempotent."""
        try:
            self.teardown()
        except Exception:
            log.exception("%s teardown failed", self.name)
        while True:
            with self._closables_lock:
                if not self._closables:
                    break
                item = self._closables.pop()
            try:
                closer = item.close if hasattr(item, "close") else item.undeclare
                closer()
            except Exception as exc:
                log.debug("closing %r: %r", item, exc)
        if self.session is not None:
            self.session.close()  # type: ignore[no-untyped-call]
            self.session = None

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def stop(self) -> None:
        self.stop_event.set()

    @classmethod
    def main(cls) -> int:
        """The process entry point: settings from file and environment, logging, ``run()``."""
        settings = cls.settings_class.load()
        logging.basicConfig(
            level=settings.log_level.upper(),
            format=f"%(asctime)s %(levelname)s {cls.name}: %(message)s",
        )
        return cls(settings).run()

    def run(self) -> int:
        """Open, serve until SIGTERM/SIGINT or ``stop()``, close. Returns the exit code."""
        install_stop_signals(self.stop_event)
        try:
            with self:
                self.serve_forever()
        except StopRequested:
            pass
        except Exception:
            log.exception("%s failed", self.name)
            return 1
        log.info("%s stopped", self.name)
        return 0

    def serve_forever(self) -> None:
        """What the process does once open: wait for a stop (the gateway runs its loop here)."""
        while self.session is not None and not self.stop_event.wait(0.5):
            pass

    # ------------------------------------------------------------------ bus helpers
    @property
    def _session(self) -> zenoh.Session:
        if self.session is None:
            raise RuntimeError(f"{self.name}: session is not open")
        return self.session

    def _track(self, item: Any) -> Any:
        with self._closables_lock:
            self._closables.append(item)
        return item

    def _get_spec(self) -> RobotSpec | None:
        return self.spec

    def _on_spec(self, msg: LatchedSpec) -> None:
        if self.spec is None or self.spec != msg.spec:
            log.info(
                "%s: robot spec %s (D=%d, M=%d)", self.name, msg.spec.name, msg.spec.D, msg.spec.M
            )
        self.spec = msg.spec

    def set_spec(self, spec: RobotSpec) -> None:
        """Use a locally known spec (the gateway, tests)."""
        self.spec = spec

    def wait_for_spec(self, timeout_s: float | None = None) -> RobotSpec:
        """The robot spec, waiting for the latched value up to ``timeout_s`` (default: the
        ``spec_wait_s`` setting).

        Raises ``RequestError`` at the deadline and ``StopRequested`` as soon as the service is
        asked to stop (so a SIGTERM during ``setup()`` is not stuck behind this wait)."""
        wait_s = self.settings.spec_wait_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + wait_s
        while self.spec is None:
            if self.stop_event.is_set():
                raise StopRequested(f"{self.name}: stopping")
            left = deadline - time.monotonic()
            if left <= 0 or self._spec_inbox is None:
                raise RequestError(f"{self.name}: no robot spec on {keys.spec(self.robot)}")
            self._spec_inbox.wait(min(0.1, left))
        return self.spec

    def subscribe(
        self, key: str, cls: type[M], handler: Callable[[M], None], capacity: int = 256
    ) -> Inbox[M]:
        """Checked subscription; ``handler`` gets only valid messages, on the inbox's thread
        (``bus_rx`` says how samples reach it)."""
        inbox = Inbox(
            self._session,
            key,
            cls,
            handler,
            self.counters,
            self._get_spec,
            capacity,
            rx=self.settings.bus_rx,
        )
        return self._track(inbox)  # type: ignore[no-any-return]

    def unsubscribe(self, inbox: Inbox[Any]) -> None:
        """Undeclare a subscription made with ``subscribe`` while the service runs (a key needed
        only for a while); its queued messages are dropped. Unknown or closed inboxes are a no-op.

        Safe from any thread, the inbox's own handler included (its worker is then not joined).
        """
        with self._closables_lock:
            at = [k for k, item in enumerate(self._closables) if item is inbox]
            if not at:
                return
            del self._closables[at[0]]
        inbox.close()

    def subscribe_latched(
        self, key: str, cls: type[M], handler: Callable[[M], None]
    ) -> LatchedInbox[M]:
        """Like ``subscribe``, and fetches the current value of a latched key at once."""
        inbox = LatchedInbox(self._session, key, cls, handler, self.counters, self._get_spec)
        return self._track(inbox)  # type: ignore[no-any-return]

    def publisher(self, key: str, cls: type[M]) -> Outbox[M]:
        return self._track(Outbox(self._session, key, cls, self.counters))  # type: ignore[no-any-return]

    def latched(self, key: str, cls: type[M]) -> Latched[M]:
        """A latched publisher: late joiners get its current value."""
        return self._track(Latched(self._session, key, cls, self.counters))  # type: ignore[no-any-return]

    # ------------------------------------------------------------------ request / reply
    def _on_status(self, query: zenoh.Query) -> None:
        with query:
            reply_with(query, keys.status(self.robot, self.name), self.status())

    def status(self) -> Status:
        """The status reply; ``status_detail()`` is made plain (numpy → lists) and cannot
        break it: an exception there is reported in ``detail["status_error"]``."""
        c = self.counters.snapshot()
        try:
            extra = plain(self.status_detail())
        except Exception as exc:
            extra = {"status_error": f"{type(exc).__name__}: {exc}"}
        detail = {
            "errors": c["errors"],
            "dropped": c["dropped"],
            "profile": self.counters.legs.snapshot(),
            **extra,
        }
        model_version, rupture_version = self.versions()
        return Status(
            service=self.name,
            msgs_in=c["msgs_in"],
            msgs_out=c["msgs_out"],
            rejects=c["rejects"],
            last_seq=c["last_seq"],
            model_version=model_version,
            rupture_version=rupture_version,
            detail=detail,
        )

    def serve(
        self, op: str, cls: type[M], handler: Callable[[M], BusMessage], capacity: int = 16
    ) -> None:
        """Answer requests on ``svc/<service>/<op>``: ``handler(request) -> reply``, on a worker.

        A malformed request is counted, logged and answered ``Reply`` code MALFORMED; an
        exception in the handler is answered code FAILED, with the exception's text. Only a get
        on exactly this key acts: a wildcard get (``rmae/**`` from an inspection tool) is dropped
        unanswered, so looking at the bus can never trigger a snapshot, restore or rupture.
        """
        key = keys.svc(self.robot, self.name, op)
        check = Checked(cls, self.counters, self._get_spec)

        def work(query: zenoh.Query) -> None:
            with query:
                payload = query.payload.to_bytes() if query.payload is not None else b"\x80"
                encoding = str(query.encoding) if query.encoding is not None else None
                request = check(key, payload, encoding)
                if request is None:
                    bad = Reply.fail(ReplyCode.MALFORMED, f"malformed {cls.SCHEMA} request")
                    reply_with(query, key, bad)
                    return
                try:
                    reply_with(query, key, handler(request))
                except Exception as exc:
                    self.counters.error(op)
                    log.exception("%s: %s failed", self.name, op)
                    failed = Reply.fail(ReplyCode.FAILED, f"{type(exc).__name__}: {exc}")
                    reply_with(query, key, failed)

        worker = self._track(Worker(f"{self.name}/{op}", work, self.counters, capacity))

        def on_query(query: zenoh.Query) -> None:
            if str(query.key_expr) == key:
                worker.put(query)
            else:
                query.drop()  # type: ignore[no-untyped-call]

        self._track(self._session.declare_queryable(key, on_query, complete=True))

    def request(
        self,
        service: str,
        op: str,
        msg: BusMessage | None,
        reply_cls: type[R],
        timeout_s: float = 2.0,
    ) -> R:
        """Send a request to ``svc/<service>/<op>``; the reply is checked against our spec."""
        key = keys.svc(self.robot, service, op)
        return request(self._session, key, msg, reply_cls, timeout_s, spec=self.spec)


__all__ = [
    "RequestError",
    "ServiceBase",
    "StopRequested",
    "install_stop_signals",
    "plain",
    "request",
]
