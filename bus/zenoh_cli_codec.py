"""Codec plugins for the ``zenoh`` command of zenoh-cli, so bus traffic can be read as JSON.

Registered in pyproject.toml under the entry-point groups ``zenoh_cli.codecs.decoders`` and
``zenoh_cli.codecs.encoders``:

    zenoh --mode client --connect tcp/127.0.0.1:7447 subscribe -k 'rmae/**' --decoder msgpack
    zenoh --mode client --connect tcp/127.0.0.1:7447 get -s 'rmae/elbow1/**' --decoder rmae

``msgpack`` prints any msgpack payload as one line of JSON; ``rmae`` also validates it as the
message its key carries (``schemas.keys``) and prints the schema name, or the decode error.
zenoh-cli calls decoders with the key and the payload only (not the encoding).
"""

from __future__ import annotations

import base64
import hashlib
import json
from typing import Any

import msgpack

from schemas import keys
from schemas.codec import BusDecodeError, decode
from schemas.messages import Reply, Status

BYTES_INLINE_MAX = 64  # longer binary fields (model blobs) print as size + digest


def _jsonable(value: Any) -> Any:
    if isinstance(value, bytes | bytearray):
        if len(value) <= BYTES_INLINE_MAX:
            return {"$base64": base64.b64encode(value).decode()}
        return {"$bytes": len(value), "sha256": hashlib.sha256(value).hexdigest()}
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, msgpack.ExtType):
        return {"$ext": value.code, "$base64": base64.b64encode(value.data).decode()}
    return value


def decode_msgpack(key: object, value: bytes) -> str:
    """zenoh-cli decoder: msgpack → one line of JSON (binary as base64 or size + sha256)."""
    obj = msgpack.unpackb(bytes(value), raw=False, strict_map_key=False)
    return json.dumps(_jsonable(obj), separators=(",", ":"))


def _message_class(key: str) -> type[Any] | None:
    try:
        parsed = keys.parse(key)
    except keys.BadKeyError:
        return None
    if parsed.kind == "svc":
        return Status if parsed.op == "status" else Reply
    return parsed.message


def decode_rmae(key: object, value: bytes) -> str:
    """zenoh-cli decoder: validate as the message of this key; prints schema + fields or error."""
    cls = _message_class(str(key))
    if cls is None:
        return json.dumps({"schema": None, "value": json.loads(decode_msgpack(key, value))})
    try:
        msg = decode(bytes(value), cls, key=str(key))
    except BusDecodeError as err:
        return json.dumps({"schema": cls.SCHEMA, "error": str(err)})
    body = _jsonable(msg.model_dump(mode="python"))
    return json.dumps({"schema": cls.SCHEMA, "value": body}, separators=(",", ":"))


def encode_msgpack(key: object, value: str) -> bytes:
    """zenoh-cli encoder: one JSON document → msgpack (puts carry no rmae encoding tag, so
    services reject them: useful to probe reject counters, not to command anything)."""
    packed: bytes = msgpack.packb(json.loads(value), use_bin_type=True)
    return packed
