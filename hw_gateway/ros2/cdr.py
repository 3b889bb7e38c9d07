"""CDR payloads of the ROS 2 messages the gateway exchanges, through the rosbags library.

rmw_zenoh sends each message as CDR with its 4-byte encapsulation header (``00 01 00 00`` for
little-endian CDR), exactly what DDS would put on the wire. The bytes come from rosbags' ROS 2 Jazzy
type store; this module only turns plain arrays into messages and back, in SI units as on the ROS
side (the conversion to the gateway's units lives in ``mapping``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any, Final

import numpy as np
from rosbags.typesys import Stores, get_typestore

JOINT_STATE: Final = "sensor_msgs/msg/JointState"
FLOAT64_MULTI_ARRAY: Final = "std_msgs/msg/Float64MultiArray"
CDR_LE_HEADER = b"\x00\x01\x00\x00"


class CdrDecodeError(ValueError):
    """A payload that is not a CDR message of the expected type."""


@cache
def typestore() -> Any:
    return get_typestore(Stores.ROS2_JAZZY)


def _cls(name: str) -> Any:
    return typestore().types[name]


@dataclass(frozen=True)
class JointStateData:
    """sensor_msgs/JointState as arrays; SI units (m or rad, m/s or rad/s, N or N m)."""

    stamp_ns: int
    name: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    frame_id: str = ""


def encode_joint_state(d: JointStateData) -> bytes:
    sec, nanosec = divmod(int(d.stamp_ns), 1_000_000_000)
    stamp = _cls("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec)
    msg = _cls(JOINT_STATE)(
        header=_cls("std_msgs/msg/Header")(stamp=stamp, frame_id=d.frame_id),
        name=list(d.name),
        position=np.asarray(d.position, dtype=np.float64),
        velocity=np.asarray(d.velocity, dtype=np.float64),
        effort=np.asarray(d.effort, dtype=np.float64),
    )
    return bytes(typestore().serialize_cdr(msg, JOINT_STATE))


def decode_joint_state(payload: bytes) -> JointStateData:
    msg = _decode(payload, JOINT_STATE)
    stamp = msg.header.stamp
    return JointStateData(
        stamp_ns=int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec),
        name=tuple(msg.name),
        position=np.asarray(msg.position, dtype=float),
        velocity=np.asarray(msg.velocity, dtype=float),
        effort=np.asarray(msg.effort, dtype=float),
        frame_id=msg.header.frame_id,
    )


def encode_float64_array(values: np.ndarray, label: str = "") -> bytes:
    """A one-dimensional Float64MultiArray (one layout dimension named ``label``)."""
    data = np.asarray(values, dtype=np.float64).ravel()
    dims = []
    if label:
        dims = [
            _cls("std_msgs/msg/MultiArrayDimension")(label=label, size=data.size, stride=data.size)
        ]
    layout = _cls("std_msgs/msg/MultiArrayLayout")(dim=dims, data_offset=0)
    msg = _cls(FLOAT64_MULTI_ARRAY)(layout=layout, data=data)
    return bytes(typestore().serialize_cdr(msg, FLOAT64_MULTI_ARRAY))


def decode_float64_array(payload: bytes) -> tuple[np.ndarray, tuple[str, ...]]:
    """The data (after ``data_offset``) and the labels of the layout's dimensions."""
    msg = _decode(payload, FLOAT64_MULTI_ARRAY)
    data = np.asarray(msg.data, dtype=float)[int(msg.layout.data_offset) :]
    return data, tuple(d.label for d in msg.layout.dim)


def _decode(payload: bytes, type_name: str) -> Any:
    if len(payload) < 4 or payload[:2] not in (b"\x00\x01", b"\x00\x00"):
        raise CdrDecodeError(f"{type_name}: payload has no CDR encapsulation header")
    try:
        return typestore().deserialize_cdr(bytes(payload), type_name)
    except Exception as exc:  # rosbags raises several kinds on truncated or foreign bytes
        raise CdrDecodeError(f"{type_name}: {type(exc).__name__}: {exc}") from None
