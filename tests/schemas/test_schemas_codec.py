"""Codec: round trips of every message, encodings, and each kind of rejection."""

from __future__ import annotations

import math

import msgpack
import pytest

from schemas import codec, keys
from schemas import messages as m
from schemas.testing import toy_robot

from .schemas_examples import examples

KEY = "rmae/toy/sensors"


def test_round_trip_every_message(spec) -> None:
    for msg in examples(spec):
        cls = type(msg)
        payload = codec.encode(msg)
        back = codec.decode(payload, cls, key=KEY, spec=spec, encoding=codec.encoding_for(cls))
        assert back == msg
        assert codec.decode_any(payload, codec.encoding_for(cls), key=KEY, spec=spec) == msg


def test_bytes_stay_binary_and_lists_stay_lists() -> None:
    spec = toy_robot()
    model = next(x for x in examples(spec) if isinstance(x, m.ModelUpdate))
    raw = msgpack.unpackb(codec.encode(model), raw=False)
    assert isinstance(raw["blob"], bytes)
    spec_msg = msgpack.unpackb(codec.encode(m.LatchedSpec(spec=spec)), raw=False)
    assert isinstance(spec_msg["spec"]["joints"][0]["range_rad"], list)


def test_encoding_string_names_schema_and_version() -> None:
    enc = codec.encoding_for(m.SensorFrame)
    assert enc == "application/msgpack;schema=rmae.SensorFrame;v=1"
    assert codec.parse_encoding(enc) == ("application/msgpack", "rmae.SensorFrame", 1)


def _frame_dict() -> dict:
    return examples(toy_robot())[0].model_dump()


@pytest.mark.parametrize(
    ("payload", "field", "kind"),
    [
        (b"\xc1", "<payload>", "msgpack"),
        (b"", "<payload>", "msgpack"),
        (msgpack.packb([1, 2, 3]), "<payload>", "type"),
        (msgpack.packb({**_frame_dict(), "theta_rad": [math.nan]}), "theta_rad.0", "finite_number"),
        (msgpack.packb({**_frame_dict(), "tension_n": "x"}), "tension_n", "list_type"),
        (msgpack.packb({k: v for k, v in _frame_dict().items() if k != "seq"}), "seq", "missing"),
        (msgpack.packb({**_frame_dict(), "seq": 2**64 - 1}), "seq", "less_than_equal"),
        (msgpack.packb({**_frame_dict(), "theta_rad": [0.0, 0.0]}), "theta_rad", "shape"),
        (msgpack.packb({**_frame_dict(), "tension_n": [0.0, 1e9, 0.0]}), "tension_n.1", "shape"),
        (msgpack.packb({**_frame_dict(), "seq": True}), "seq", "int_type"),
        (msgpack.packb(_frame_dict()) + b"\x00", "<payload>", "msgpack"),
    ],
)
def test_rejections_name_key_schema_field(payload, field, kind) -> None:
    with pytest.raises(codec.BusDecodeError) as err:
        codec.decode(payload, m.SensorFrame, key=KEY, spec=toy_robot())
    e = err.value
    assert (e.key, e.schema, e.field, e.kind) == (KEY, "rmae.SensorFrame", field, kind)
    assert KEY in str(e) and "rmae.SensorFrame" in str(e) and field in str(e)


@pytest.mark.parametrize(
    "encoding",
    [
        "application/json;schema=rmae.SensorFrame;v=1",
        "application/msgpack;schema=rmae.LengthCommand;v=1",
        "application/msgpack;schema=rmae.SensorFrame;v=2",
        "application/msgpack;schema=rmae.SensorFrame",
        "application/msgpack;schema=rmae.SensorFrame;v=" + "9" * 5000,
        "",
    ],
)
def test_wrong_encoding_is_rejected(encoding) -> None:
    payload = codec.encode(examples(toy_robot())[0])
    with pytest.raises(codec.BusDecodeError) as err:
        codec.decode(payload, m.SensorFrame, key=KEY, encoding=encoding)
    assert err.value.field == "<encoding>"


def test_decode_any_rejects_unknown_schema() -> None:
    with pytest.raises(codec.BusDecodeError, match="unknown schema"):
        codec.decode_any(b"\x80", "application/msgpack;schema=rmae.Nope;v=1", key=KEY)


def test_non_bytes_payload_is_rejected() -> None:
    with pytest.raises(codec.BusDecodeError):
        codec.decode("text", m.SensorFrame, key=KEY)  # type: ignore[arg-type]


def test_keys_builders_and_parse() -> None:
    assert keys.sensors("elbow1") == "rmae/elbow1/sensors"
    assert keys.svc("arm5", "model-store", "snapshot") == "rmae/arm5/svc/model-store/snapshot"
    assert keys.alive("arm5", "learner") == "rmae/arm5/alive/learner"
    assert keys.status("arm5", "learner") == "rmae/arm5/svc/learner/status"
    assert keys.parse("rmae/arm5/rupture").message is m.RuptureState
    assert keys.parse("rmae/arm5/svc/verifier/verify").op == "verify"
    assert keys.parse("rmae/arm5/alive/verifier").service == "verifier"
    for bad in ["", "a/b", "a#", "a?", "@x", "*", "**", "a$b", "a b"]:
        with pytest.raises(keys.BadKeyError):
            keys.sensors(bad)
        with pytest.raises(keys.BadKeyError):
            keys.alive("elbow1", bad)
    for bad_key in ["rmae/x", "zzz/x/sensors", "rmae/x/unknown", "rmae/x/svc/a", "rmae//sensors"]:
        with pytest.raises(keys.BadKeyError):
            keys.parse(bad_key)


@pytest.mark.parametrize(
    ("pattern", "key", "expected"),
    [
        ("rmae/**", "rmae/elbow1/sensors", True),
        ("rmae/*/sensors", "rmae/elbow1/sensors", True),
        ("rmae/*/sensors", "rmae/elbow1/svc/a/status", False),
        ("rmae/elbow1/svc/**", "rmae/elbow1/svc/a/status", True),
        ("rmae/**/status", "rmae/elbow1/svc/a/status", True),
        ("rmae/elbow1/sens*", "rmae/elbow1/sensors", True),
        ("rmae/elbow1", "rmae/elbow1/sensors", False),
    ],
)
def test_key_glob(pattern, key, expected) -> None:
    assert keys.matches(pattern, key) is expected
