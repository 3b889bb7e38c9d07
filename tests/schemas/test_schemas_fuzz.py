"""Property-based fuzz of the codec: nothing but BusDecodeError ever leaves decode."""

from __future__ import annotations

import msgpack
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from schemas import codec
from schemas import messages as m
from schemas.testing import toy_robot

from .schemas_examples import examples

SPEC = toy_robot(2, 4)
EXAMPLES = examples(SPEC)
# a request without fields (LatestModelRequest, ...) has no field to mutate
WITH_FIELDS = [i for i, msg in enumerate(EXAMPLES) if msg.model_dump()]
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.binary(max_size=20),
)
values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=20,
)


def _decode_all_ways(payload: bytes, cls: type[m.BusMessage]) -> None:
    for spec in (None, SPEC):
        try:
            msg = codec.decode(payload, cls, key="rmae/toy/x", spec=spec)
        except codec.BusDecodeError as exc:
            assert exc.key == "rmae/toy/x" and exc.field
            continue
        assert isinstance(msg, cls)
        if spec is not None:
            msg.check(spec)  # whatever decoded really fits the robot


@FUZZ
@given(st.binary(max_size=300), st.sampled_from(m.ALL_MESSAGES))
def test_random_bytes(payload: bytes, cls: type[m.BusMessage]) -> None:
    _decode_all_ways(payload, cls)


def _mutate(d: dict, path: list, value: object, action: str) -> None:
    target = d
    for p in path[:-1]:
        target = target[p]
    last = path[-1]
    if action == "drop" and isinstance(target, dict):
        del target[last]
    elif action == "nest":
        target[last] = [[[target[last]]]]
    else:
        target[last] = value


def _paths(obj: object, prefix: list) -> list[list]:
    out = [prefix] if prefix else []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _paths(v, [*prefix, k])
    elif isinstance(obj, list):
        for i, v in enumerate(obj[:3]):
            out += _paths(v, [*prefix, i])
    return out


@FUZZ
@given(
    st.sampled_from(WITH_FIELDS),
    st.data(),
    values,
    st.sampled_from(["set", "drop", "nest"]),
)
def test_near_valid_payloads(index: int, data: st.DataObject, value: object, action: str) -> None:
    msg = EXAMPLES[index]
    d = msg.model_dump(mode="python")
    d = msgpack.unpackb(msgpack.packb(d, use_bin_type=True), raw=False)  # plain lists/dicts
    path = data.draw(st.sampled_from(_paths(d, [])))
    _mutate(d, path, value, action)
    payload = msgpack.packb(d, use_bin_type=True)
    _decode_all_ways(payload, type(msg))


@FUZZ
@given(st.sampled_from(range(len(EXAMPLES))), st.data())
def test_corrupted_valid_payloads(index: int, data: st.DataObject) -> None:
    msg = EXAMPLES[index]
    payload = bytearray(codec.encode(msg))
    cut = data.draw(st.integers(min_value=0, max_value=len(payload)))
    flips = data.draw(st.lists(st.integers(0, len(payload) - 1), max_size=4))
    for i in flips:
        payload[i] ^= data.draw(st.integers(1, 255))
    _decode_all_ways(bytes(payload[:cut] if cut else payload), type(msg))


def test_deep_nesting_and_huge_containers() -> None:
    deep = b"\x91" * 200_000 + b"\xc0"  # a list nested 200k deep
    huge_array = b"\xdd\xff\xff\xff\xff"  # claims 4 G elements, has none
    huge_map = b"\xdf\xff\xff\xff\xff"
    for payload in (deep, huge_array, huge_map, b"\xc7\x01\x05x"):  # ...and an ext type
        for cls in (m.SensorFrame, m.ModelUpdate, m.Status):
            _decode_all_ways(payload, cls)
    deep_dict = {"service": "s", "detail": {}}
    node = deep_dict["detail"]
    for _ in range(400):
        node["x"] = {}
        node = node["x"]
    _decode_all_ways(msgpack.packb(deep_dict), m.Status)


encodings = st.one_of(
    st.text(max_size=60),
    st.sampled_from([codec.encoding_for(c) for c in m.ALL_MESSAGES]),
    st.builds(
        lambda s, v: f"application/msgpack;schema={s};v={v}",
        st.sampled_from([*m.BY_SCHEMA, "rmae.Nope", ""]),
        st.text(max_size=12),
    ),
)


@FUZZ
@given(st.sampled_from(range(len(EXAMPLES))), encodings, st.booleans())
def test_decode_any_with_random_encodings(index: int, encoding: str, corrupt: bool) -> None:
    payload = codec.encode(EXAMPLES[index])
    if corrupt:
        payload = payload[: len(payload) // 2]
    for spec in (None, SPEC):
        try:
            msg = codec.decode_any(payload, encoding, key="rmae/toy/x", spec=spec)
        except codec.BusDecodeError:
            continue
        media, schema, version = codec.parse_encoding(encoding)
        assert (media, schema, version) == ("application/msgpack", msg.SCHEMA, msg.VERSION)
        if type(msg) is type(EXAMPLES[index]):
            assert msg == EXAMPLES[index]
