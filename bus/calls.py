"""Request/reply helpers and process signals shared by services and tools."""

from __future__ import annotations

import logging
import signal
import threading
from types import FrameType
from typing import Any, TypeVar

import zenoh

from bus.endpoints import first_ok, sample_parts
from schemas._base import BusMessage
from schemas.codec import BusDecodeError, decode, encode, encoding_for
from schemas.messages import Reply, ReplyCode
from schemas.robot import RobotSpec

log = logging.getLogger("rmae.runtime")
R = TypeVar("R", bound=BusMessage)


class RequestError(RuntimeError):
    """A request got no valid reply in time (``code`` None), or was answered ``ok=False``
    (``code`` says why: callers branch on it, never on the text)."""

    def __init__(self, message: str, code: ReplyCode | None = None) -> None:
        super().__init__(message)
        self.code = code


class StopRequested(RuntimeError):  # noqa: N818 - a signal, not a failure
    """Raised by waits inside a service when it is being stopped; ``run()`` exits cleanly."""


def request(
    session: zenoh.Session,
    key: str,
    msg: BusMessage | None,
    reply_cls: type[R],
    timeout_s: float = 2.0,
    spec: RobotSpec | None = None,
) -> R:
    """One get on ``key`` with ``msg`` as payload; raises ``RequestError`` without a valid reply."""
    kwargs: dict[str, Any] = {"timeout": timeout_s}
    if msg is not None:
        kwargs["payload"] = encode(msg)
        kwargs["encoding"] = zenoh.Encoding(encoding_for(type(msg)))
    sample = first_ok(session.get(key, **kwargs))
    if sample is None:
        raise RequestError(f"no reply on {key} within {timeout_s} s")
    k, payload, encoding = sample_parts(sample)
    try:
        if reply_cls is not Reply and encoding == encoding_for(Reply):
            refused = decode(payload, Reply, key=k, encoding=encoding)
            raise RequestError(f"{key}: {refused.error}", refused.code)
        return decode(payload, reply_cls, key=k, spec=spec, encoding=encoding)
    except BusDecodeError as err:
        raise RequestError(str(err)) from err


def plain(value: Any) -> Any:
    """``value`` as msgpack-able plain data: numpy scalars/arrays, tuples, sets, paths ..."""
    if value is None or isinstance(value, bool | int | float | str | bytes):
        return value
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        return [plain(v) for v in value]
    tolist = getattr(value, "tolist", None)  # numpy arrays and scalars
    if callable(tolist):
        return plain(tolist())
    return str(value)


def install_stop_signals(event: threading.Event) -> None:
    """SIGTERM and SIGINT set ``event`` (a process that is PID 1 needs this to stop at all)."""
    if threading.current_thread() is not threading.main_thread():
        return

    def on_signal(signum: int, frame: FrameType | None) -> None:
        log.info("signal %d: stopping", signum)
        event.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)


def open_session(conf: zenoh.Config, stop: threading.Event, what: str) -> zenoh.Session | None:
    """``zenoh.open`` waits for a router forever: wait for it on a helper thread so that a stop
    request (SIGTERM) still ends a process whose router never came. None if stopped first."""
    box: dict[str, Any] = {}
    done = threading.Event()

    def target() -> None:
        try:
            box["session"] = zenoh.open(conf)
        except BaseException as exc:
            box["error"] = exc
        done.set()

    threading.Thread(target=target, name="rmae-open", daemon=True).start()
    waited = 0.0
    while not done.wait(0.1):
        waited += 0.1
        if stop.is_set():
            return None
        if abs(waited - 2.0) < 0.05:
            log.warning("waiting for a router: %s", what)
    if "error" in box:
        raise box["error"]
    session: zenoh.Session = box["session"]
    return session
