"""Bus recordings as MCAP files: one channel per key expression, payloads exactly as on the bus.

Channels: topic = the key expression, message encoding ``msgpack``, channel metadata naming the
zenoh encoding, schema and version; the schema record carries the message's JSON Schema (encoding
``jsonschema``) so tools can show the fields. Foxglove opens these files and lists every topic with
its times; its panels decode JSON but not msgpack, so ``BusRecorder(path, message_encoding="json")``
stores every rmae message as JSON (blobs base64) for plotting in Foxglove. ``BusReader`` gives
back bus payloads (msgpack) either way.

Crash safety: messages are written in small chunks, and the file is flushed at least every
``flush_interval_s``; if the process dies, everything up to the last written chunk can be read
back (``BusReader`` scans the file linearly and stops cleanly at a torn tail, setting
``truncated``). Only ``close()`` writes the summary section that makes seeking fast.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, NamedTuple

from mcap.records import Channel, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from schemas._base import BusMessage
from schemas.codec import BusDecodeError, decode_any, encode, encoding_for, parse_encoding
from schemas.keys import matches
from schemas.messages import BY_SCHEMA
from schemas.robot import RobotSpec

MESSAGE_ENCODING = "msgpack"
PROFILE = "rmae"
LIBRARY = "rmae-bus recording 1"


class BusRecord(NamedTuple):
    """One recorded bus sample: key, zenoh encoding, message time [ns], raw payload."""

    key: str
    encoding: str
    t_ns: int
    payload: bytes


class BusRecorder:
    """Appends bus samples to an MCAP file; thread-safe; use as a context manager."""

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_size_bytes: int = 64 * 1024,
        flush_interval_s: float = 0.5,
        compression: str = "zstd",
        metadata: dict[str, str] | None = None,
        message_encoding: str = MESSAGE_ENCODING,
    ) -> None:
        if message_encoding not in (MESSAGE_ENCODING, "json"):
            raise ValueError(f"message_encoding must be msgpack or json, not {message_encoding!r}")
        self.path = Path(path)
        self._as_json = message_encoding == "json"
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}.get(
            compression, CompressionType.NONE
        )
        self._writer = Writer(self._file, chunk_size=chunk_size_bytes, compression=kind)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        if metadata:
            self._writer.add_metadata("rmae", dict(metadata))
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str, str], int] = {}
        self._lock = threading.Lock()
        self._flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()
        self._closed = False
        self.count = 0

    def _schema_id(self, schema: str | None) -> int:
        if schema is None or schema not in BY_SCHEMA:
            return 0  # MCAP: no schema
        if schema not in self._schemas:
            data = json.dumps(BY_SCHEMA[schema].model_json_schema()).encode()
            self._schemas[schema] = self._writer.register_schema(schema, "jsonschema", data)
        return self._schemas[schema]

    def _channel_id(self, key: str, encoding: str, message_encoding: str) -> int:
        cid = self._channels.get((key, encoding, message_encoding))
        if cid is None:
            _, schema, version = parse_encoding(encoding)
            meta = {"encoding": encoding, "schema": schema or "", "version": str(version or "")}
            cid = self._writer.register_channel(
                key, message_encoding, self._schema_id(schema), metadata=meta
            )
            self._channels[(key, encoding, message_encoding)] = cid
        return cid

    def _as_stored(self, key: str, payload: bytes, encoding: str) -> tuple[bytes, str]:
        if self._as_json:
            try:
                msg = decode_any(payload, encoding, key=key)
                return msg.model_dump_json().encode(), "json"
            except BusDecodeError:
                pass  # not an rmae message: kept as it came
        return bytes(payload), MESSAGE_ENCODING

    def write(
        self, key: str, payload: bytes, encoding: str, t_ns: int, log_time_ns: int | None = None
    ) -> None:
        """Record one sample; ``t_ns`` is the message time, ``log_time_ns`` defaults to it."""
        with self._lock:
            if self._closed:
                raise ValueError(f"recorder {self.path} is closed")
            data, message_encoding = self._as_stored(key, payload, str(encoding))
            cid = self._channel_id(key, str(encoding), message_encoding)
            log = t_ns if log_time_ns is None else log_time_ns
            self._writer.add_message(cid, log, data, t_ns, sequence=self.count)
            self.count += 1
            if time.monotonic() - self._last_flush >= self._flush_interval_s:
                self._flush_locked()

    def write_message(
        self, key: str, msg: BusMessage, t_ns: int, log_time_ns: int | None = None
    ) -> None:
        """Encode ``msg`` with the bus codec and record it."""
        self.write(key, encode(msg), encoding_for(type(msg)), t_ns, log_time_ns)

    def _flush_locked(self) -> None:
        self._writer.flush()  # type: ignore[no-untyped-call]
        self._file.flush()
        self._last_flush = time.monotonic()

    def flush(self) -> None:
        """Write the chunk in progress to disk now."""
        with self._lock:
            if not self._closed:
                self._flush_locked()

    def close(self) -> None:
        """Finish the file (summary and footer) and close it. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.finish()  # type: ignore[no-untyped-call]
            self._file.close()

    def __enter__(self) -> BusRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class BusReader:
    """Reads a recording in file order, including one whose writer died (``truncated``)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.truncated = False
        self.error: str | None = None
        self.metadata: dict[str, str] = {}

    def __iter__(self) -> Iterator[BusRecord]:
        return self.records()

    def entries(
        self,
        keys: str | Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[BusRecord, int]]:
        """(record, log time [ns]) pairs whose key matches a glob in ``keys`` and t_ns in range."""
        patterns = [keys] if isinstance(keys, str) else list(keys) if keys is not None else None
        channels: dict[int, Channel] = {}
        self.truncated, self.error = False, None
        with open(self.path, "rb") as f:
            records = StreamReader(f, validate_crcs=True).records
            while True:
                try:
                    rec = next(records)
                except StopIteration:
                    break
                except Exception as exc:  # a torn or corrupt tail: keep what came before it
                    self.truncated, self.error = True, repr(exc)[:300]
                    break
                if isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    ch = channels[rec.channel_id]
                    if patterns is not None and not any(matches(p, ch.topic) for p in patterns):
                        continue
                    t = rec.publish_time
                    if (start_ns is not None and t < start_ns) or (
                        end_ns is not None and t >= end_ns
                    ):
                        continue
                    enc = ch.metadata.get("encoding", "")
                    yield BusRecord(ch.topic, enc, t, _bus_payload(ch, rec.data)), rec.log_time
                elif isinstance(rec, Metadata) and rec.name == "rmae":
                    self.metadata = dict(rec.metadata)

    def records(
        self,
        keys: str | Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[BusRecord]:
        """Raw records, optionally filtered by key glob(s) and a half-open t_ns range."""
        for rec, _ in self.entries(keys, start_ns, end_ns):
            yield rec

    def messages(
        self,
        keys: str | Iterable[str] | None = None,
        spec: RobotSpec | None = None,
        *,
        skip_invalid: bool = False,
    ) -> Iterator[tuple[BusRecord, BusMessage]]:
        """Records decoded with the bus codec (``BusDecodeError`` unless ``skip_invalid``)."""
        for rec in self.records(keys):
            try:
                yield rec, decode_any(rec.payload, rec.encoding, key=rec.key, spec=spec)
            except BusDecodeError:
                if not skip_invalid:
                    raise

    def topics(self) -> dict[str, int]:
        """Message count per key."""
        counts: dict[str, int] = {}
        for rec in self.records():
            counts[rec.key] = counts.get(rec.key, 0) + 1
        return counts


def _bus_payload(channel: Channel, data: bytes) -> bytes:
    """JSON-stored rmae messages go back to their msgpack bus form."""
    cls = BY_SCHEMA.get(channel.metadata.get("schema", ""))
    if channel.message_encoding != "json" or cls is None:
        return bytes(data)
    try:
        return encode(cls.model_validate_json(data))
    except ValueError:
        return bytes(data)


def read_all(path: str | Path, keys: str | None = None) -> list[BusRecord]:
    """Every record of a recording (convenience for tests and small files)."""
    return list(BusReader(path).records(keys))


__all__ = ["BusReader", "BusRecord", "BusRecorder", "read_all"]
