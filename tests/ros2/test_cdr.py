"""CDR bytes of our messages equal rosbags' reference encoding and a hand-written layout."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from hw_gateway.ros2.cdr import (
    FLOAT64_MULTI_ARRAY,
    JOINT_STATE,
    CdrDecodeError,
    JointStateData,
    decode_float64_array,
    decode_joint_state,
    encode_float64_array,
    encode_joint_state,
    typestore,
)


def _ref_joint_state(
    sec: int, nanosec: int, names: list[str], pos: list[float], eff: list[float]
) -> bytes:
    t = typestore().types
    msg = t[JOINT_STATE](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=""
        ),
        name=names,
        position=np.array(pos),
        velocity=np.array([], dtype=np.float64),
        effort=np.array(eff),
    )
    return bytes(typestore().serialize_cdr(msg, JOINT_STATE))


def test_joint_state_equals_library_reference() -> None:
    d = JointStateData(
        3_000_000_007,
        ("m1", "m2", "m3"),
        np.array([0.1, 0.2, 0.3]),
        np.array([]),
        np.array([10.0, 20.0, 30.0]),
    )
    raw = encode_joint_state(d)
    assert raw == _ref_joint_state(3, 7, ["m1", "m2", "m3"], [0.1, 0.2, 0.3], [10.0, 20.0, 30.0])
    back = decode_joint_state(raw)
    assert back.stamp_ns == d.stamp_ns and back.name == d.name
    np.testing.assert_array_equal(back.position, d.position)
    np.testing.assert_array_equal(back.effort, d.effort)


def test_joint_state_byte_layout_by_hand() -> None:
    d = JointStateData(1_000_000_002, ("a",), np.array([0.5]), np.array([]), np.array([]), "f")
    # offsets count from the end of the 4-byte encapsulation header, as CDR alignment does
    expected = b"".join(
        [
            b"\x00\x01\x00\x00",  # encapsulation: CDR little endian, options 0
            struct.pack("<iI", 1, 2),  # header.stamp sec, nanosec
            struct.pack("<I", 2),
            b"f\x00",
            b"\x00\x00",  # frame_id: length incl. NUL, pad to 4
            struct.pack("<I", 1),
            struct.pack("<I", 2),
            b"a\x00",
            b"\x00\x00",  # name[]: count, "a"
            # position[]: the count ends at offset 32 (after the header), already 8-aligned
            struct.pack("<I", 1),
            struct.pack("<d", 0.5),
            struct.pack("<I", 0),  # velocity[] empty
            struct.pack("<I", 0),  # effort[] empty
        ]
    )
    assert encode_joint_state(d) == expected


def test_float64_multi_array_equals_library_reference() -> None:
    t = typestore().types
    dim = t["std_msgs/msg/MultiArrayDimension"](label="muscles", size=3, stride=3)
    ref = t[FLOAT64_MULTI_ARRAY](
        layout=t["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0),
        data=np.array([0.11, 0.12, 0.13]),
    )
    raw = encode_float64_array(np.array([0.11, 0.12, 0.13]), label="muscles")
    assert raw == bytes(typestore().serialize_cdr(ref, FLOAT64_MULTI_ARRAY))
    data, labels = decode_float64_array(raw)
    assert labels == ("muscles",)
    np.testing.assert_array_equal(data, [0.11, 0.12, 0.13])


def test_data_offset_is_honoured() -> None:
    t = typestore().types
    msg = t[FLOAT64_MULTI_ARRAY](
        layout=t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=1),
        data=np.array([9.0, 1.0, 2.0]),
    )
    data, _ = decode_float64_array(bytes(typestore().serialize_cdr(msg, FLOAT64_MULTI_ARRAY)))
    np.testing.assert_array_equal(data, [1.0, 2.0])


def test_foreign_or_truncated_payloads_are_refused() -> None:
    good = encode_float64_array(np.array([1.0, 2.0]))
    for bad in (b"", b"\x07\x07\x00\x00" + good[4:], good[:-5], b"{json: 1}"):
        with pytest.raises(CdrDecodeError):
            decode_float64_array(bad)
    with pytest.raises(CdrDecodeError):
        decode_joint_state(good[:10])


def test_padding_before_a_double_by_hand() -> None:
    d = JointStateData(0, (), np.array([]), np.array([]), np.array([]), "fghij")
    raw = encode_joint_state(d)
    # frame_id "fghij\0" ends at 18, pad to 20; name count 20..24, position count 24..28
    assert raw[4 + 8 : 4 + 12] == struct.pack("<I", 6) and raw[4 + 18 : 4 + 20] == b"\x00\x00"
    assert raw[4 + 20 : 4 + 28] == struct.pack("<II", 0, 0) and len(raw) == 4 + 36
    one = encode_joint_state(
        JointStateData(0, ("x",), np.array([2.0]), np.array([]), np.array([]), "fghij")
    )
    # name "x": count 20..24, len 24..28, "x\0" 28..30, pad 30..32, position count 32..36,
    # pad 36..40
    assert one[4 + 36 : 4 + 40] == b"\x00" * 4 and one[4 + 40 : 4 + 48] == struct.pack("<d", 2.0)
