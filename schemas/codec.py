"""The one bus codec: msgpack of a pydantic message, tagged with an encoding naming its schema.

``encode`` packs ``model_dump()`` (bytes stay msgpack bin, tuples become arrays); ``decode`` is the
only way bytes from the bus become messages. It validates everything (msgpack, types, finite
floats, shapes against D and M, ranges, the encoding's schema and version) and raises exactly one
error type, ``BusDecodeError``, whose message names the key, the schema and the field.
"""

from __future__ import annotations

import re
from typing import Any, TypeVar

import msgpack
from pydantic import ValidationError

from schemas._base import BusMessage, MessageCheckError
from schemas.messages import BY_SCHEMA
from schemas.robot import RobotSpec

MEDIA_TYPE = "application/msgpack"
MAX_PAYLOAD_BYTES = 96 * 1024 * 1024
_VERSION = re.compile(r"[0-9]{1,9}")

M = TypeVar("M", bound=BusMessage)


class BusDecodeError(ValueError):
    """A payload from the bus was rejected; it must be counted and never acted on."""

    def __init__(self, key: str, schema: str, field: str, reason: str) -> None:
        super().__init__(f"rejected {schema} on {key!r}: field {field!r}: {reason}")
        self.key = key
        self.schema = schema
        self.field = field
        self.reason = reason

    @property
    def kind(self) -> str:
        """A short, bounded reason class for reject counters (``shape``, ``msgpack``, ...)."""
        return self.reason.split(":", 1)[0]


def encoding_for(cls: type[BusMessage]) -> str:
    """The zenoh encoding string of ``cls``: ``application/msgpack;schema=rmae.X;v=N``."""
    return f"{MEDIA_TYPE};schema={cls.SCHEMA};v={cls.VERSION}"


def parse_encoding(encoding: str) -> tuple[str, str | None, int | None]:
    """Split an encoding string into (media type, schema, version); missing parts are None."""
    parts = [p.strip() for p in str(encoding).split(";")]
    params: dict[str, str] = {}
    for p in parts[1:]:
        name, _, value = p.partition("=")
        params[name.strip()] = value.strip()
    version = params.get("v", "")
    return parts[0], params.get("schema"), int(version) if _VERSION.fullmatch(version) else None


def encode(msg: BusMessage) -> bytes:
    """msgpack bytes of ``msg``."""
    packed: bytes = msgpack.packb(msg.model_dump(mode="python"), use_bin_type=True)
    return packed


def _check_encoding(key: str, cls: type[BusMessage], encoding: str) -> None:
    media, schema, version = parse_encoding(encoding)
    if media != MEDIA_TYPE:
        raise BusDecodeError(key, cls.SCHEMA, "<encoding>", f"encoding: media type {media!r}")
    if schema != cls.SCHEMA:
        raise BusDecodeError(key, cls.SCHEMA, "<encoding>", f"encoding: schema {schema!r}")
    if version != cls.VERSION:
        raise BusDecodeError(key, cls.SCHEMA, "<encoding>", f"encoding: version {version!r}")


def _unpack(key: str, schema: str, payload: bytes) -> dict[str, Any]:
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise BusDecodeError(key, schema, "<payload>", f"type: {type(payload).__name__}")
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise BusDecodeError(key, schema, "<payload>", f"size: {len(payload)} bytes")
    try:
        obj = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=True, use_list=True)
    except Exception as exc:  # msgpack raises many types (ExtraData, ValueError, StackError, ...)
        raise BusDecodeError(key, schema, "<payload>", f"msgpack: {exc!r}"[:300]) from None
    if not isinstance(obj, dict):
        raise BusDecodeError(key, schema, "<payload>", f"type: top level is {type(obj).__name__}")
    return obj


def _first_error(exc: ValidationError) -> tuple[str, str]:
    err = exc.errors(include_url=False, include_input=True)[0]
    field = ".".join(str(p) for p in err["loc"]) or "<message>"
    got = ""
    if err["type"] not in ("missing", "extra_forbidden") and not isinstance(err["input"], dict):
        got = f" (got {_short(err['input'])})"
    return field, f"{err['type']}: {err['msg']}{got}"[:300]


def _short(value: object, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def decode(
    payload: bytes,
    cls: type[M],
    *,
    key: str,
    spec: RobotSpec | None = None,
    encoding: str | None = None,
) -> M:
    """Validate ``payload`` as ``cls``; with ``spec`` also shapes and ranges for that robot.

    Raises ``BusDecodeError`` and nothing else.
    """
    schema = getattr(cls, "SCHEMA", "") or getattr(cls, "__name__", "?")
    if encoding is not None:
        _check_encoding(key, cls, encoding)
    obj = _unpack(key, schema, payload)
    try:
        msg = cls.model_validate(obj)
        if spec is not None:
            msg.check(spec)
    except ValidationError as exc:
        field, reason = _first_error(exc)
        raise BusDecodeError(key, schema, field, reason) from None
    except MessageCheckError as exc:
        raise BusDecodeError(key, schema, exc.field, f"shape: {exc.reason}") from None
    except Exception as exc:  # RecursionError, OverflowError, ... must not escape the edge
        raise BusDecodeError(key, schema, "<message>", f"invalid: {exc!r}"[:300]) from None
    return msg


def decode_any(
    payload: bytes, encoding: str, *, key: str, spec: RobotSpec | None = None
) -> BusMessage:
    """Decode by the schema named in ``encoding`` (for recorders, replay and inspection tools)."""
    _, schema, _ = parse_encoding(encoding)
    cls = BY_SCHEMA.get(schema or "")
    if cls is None:
        raise BusDecodeError(key, str(schema), "<encoding>", f"encoding: unknown schema {schema!r}")
    return decode(payload, cls, key=key, spec=spec, encoding=encoding)


def to_plain(payload: bytes) -> Any:
    """msgpack → plain Python (lists, dicts, bytes); no validation. For printing only."""
    return msgpack.unpackb(bytes(payload), raw=False, strict_map_key=False)
