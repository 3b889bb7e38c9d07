"""The wire conventions of rmw_zenoh (ROS 2 on Zenoh), so the gateway can join a ROS 2 graph.

What a ROS 2 node on rmw_zenoh puts on Zenoh, after rmw_zenoh's design document:

- data key of a topic: ``<domain_id>/<fully qualified name without its leading slash>/<DDS type
  name>/<RIHS01 type hash>``, e.g. ``0/robot1/chatter/std_msgs::msg::dds_::String_/RIHS01_df66...``;
- a liveliness token per node and per publisher/subscription, under the hermetic chunk
  ``@ros2_lv``: ``@ros2_lv/<domain>/<zenoh id>/<node id>/<entity id>/<NN|MP|MS|SS|SC>/<enclave>/
  <namespace>/<node name>[/<topic>/<type>/<hash>/<qos>]``, names mangled (every ``/`` becomes
  ``%``), the QoS in rmw_zenoh's compact text where a value equal to the default is left empty;
- the GID of an entity: the 128-bit XXH3 of its liveliness key expression (low half first);
- an attachment on every sample: sequence number (int64 LE, from 1 per publisher), source
  timestamp (int64 LE, ns since the UNIX epoch), the GID as a sequence (LEB128 length 16, then 16
  bytes): 33 bytes in all.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass, replace

import xxhash

from hw_gateway.ros2.typehash import type_hash

ADMIN_SPACE = "@ros2_lv"
GID_SIZE = 16
_ATTACHMENT = struct.Struct("<qqB")
ATTACHMENT_SIZE = _ATTACHMENT.size + GID_SIZE


class RmwFormatError(ValueError):
    """A key expression, token or attachment that does not follow rmw_zenoh's format."""


class EntityKind(enum.StrEnum):
    NODE = "NN"
    PUBLISHER = "MP"
    SUBSCRIPTION = "MS"
    SERVICE = "SS"
    CLIENT = "SC"


# ------------------------------------------------------------------------------ names and types


def mangle(name: str) -> str:
    """``/robot1/chatter`` -> ``%robot1%chatter`` (Zenoh chunks cannot hold the ROS separator)."""
    return name.replace("/", "%")


def demangle(chunk: str) -> str:
    return chunk.replace("%", "/")


def dds_type_name(ros_type: str) -> str:
    """``sensor_msgs/msg/JointState`` -> ``sensor_msgs::msg::dds_::JointState_``."""
    parts = ros_type.split("/")
    if len(parts) != 3 or not all(parts):
        raise RmwFormatError(f"type {ros_type!r} is not <package>/<msg|srv>/<Name>")
    pkg, kind, name = parts
    return f"{pkg}::{kind}::dds_::{name}_"


def fully_qualified(topic: str, namespace: str = "/") -> str:
    """A relative topic name joined to the node namespace; absolute names are kept."""
    fq = topic if topic.startswith("/") else namespace.rstrip("/") + "/" + topic
    if "//" in fq or fq.endswith("/") or len(fq) < 2:
        raise RmwFormatError(f"topic {topic!r} in namespace {namespace!r} is not a valid name")
    return fq


def topic_key(domain_id: int, topic_fq: str, ros_type: str, hash_rihs01: str | None = None) -> str:
    """The data key expression of a topic (inner slashes kept, outer ones stripped)."""
    if not topic_fq.startswith("/"):
        raise RmwFormatError(f"topic {topic_fq!r} is not fully qualified")
    h = hash_rihs01 or type_hash(ros_type)
    return f"{domain_id}/{topic_fq.strip('/')}/{dds_type_name(ros_type)}/{h}"


# ------------------------------------------------------------------------------ QoS


class Reliability(enum.IntEnum):
    SYSTEM_DEFAULT = 0
    RELIABLE = 1
    BEST_EFFORT = 2


class Durability(enum.IntEnum):
    SYSTEM_DEFAULT = 0
    TRANSIENT_LOCAL = 1
    VOLATILE = 2


class History(enum.IntEnum):
    SYSTEM_DEFAULT = 0
    KEEP_LAST = 1
    KEEP_ALL = 2


INFINITE_S, INFINITE_NS = 9223372036, 854775807  # RMW_DURATION_INFINITE
LIVELINESS_AUTOMATIC = 1


@dataclass(frozen=True)
class Qos:
    """A QoS profile; the defaults are rmw_zenoh's (reliable, volatile, keep last 42, infinite)."""

    reliability: int = Reliability.RELIABLE
    durability: int = Durability.VOLATILE
    history: int = History.KEEP_LAST
    depth: int = 42
    deadline: tuple[int, int] = (INFINITE_S, INFINITE_NS)
    lifespan: tuple[int, int] = (INFINITE_S, INFINITE_NS)
    liveliness: int = LIVELINESS_AUTOMATIC
    lease: tuple[int, int] = (INFINITE_S, INFINITE_NS)

    def to_keyexpr(self) -> str:
        """rmw_zenoh's compact text, e.g. ``::,10:,:,:,,`` for depth 10 and all else default."""
        d = Qos()

        def v(x: int, dflt: int) -> str:
            return "" if x == dflt else str(int(x))

        parts = [
            v(self.reliability, d.reliability),
            v(self.durability, d.durability),
            f"{v(self.history, d.history)},{v(self.depth, d.depth)}",
            ",".join(v(a, b) for a, b in zip(self.deadline, d.deadline, strict=True)),
            ",".join(v(a, b) for a, b in zip(self.lifespan, d.lifespan, strict=True)),
            ",".join(
                v(a, b) for a, b in zip((self.liveliness, *self.lease), (1, *d.lease), strict=True)
            ),
        ]
        return ":".join(parts)

    @classmethod
    def from_keyexpr(cls, text: str) -> Qos:
        parts = text.split(":")
        sizes = [1, 1, 2, 2, 2, 3]
        split = [p.split(",") for p in parts]
        if len(parts) != 6 or [len(s) for s in split] != sizes:
            raise RmwFormatError(f"QoS {text!r} does not have rmw_zenoh's 6 components")
        d = cls()
        try:
            vals = [[int(x) if x else None for x in s] for s in split]
        except ValueError as exc:
            raise RmwFormatError(f"QoS {text!r}: {exc}") from None

        def pick(x: int | None, dflt: int) -> int:
            return dflt if x is None else x

        return replace(
            d,
            reliability=pick(vals[0][0], d.reliability),
            durability=pick(vals[1][0], d.durability),
            history=pick(vals[2][0], d.history),
            depth=pick(vals[2][1], d.depth),
            deadline=(pick(vals[3][0], d.deadline[0]), pick(vals[3][1], d.deadline[1])),
            lifespan=(pick(vals[4][0], d.lifespan[0]), pick(vals[4][1], d.lifespan[1])),
            liveliness=pick(vals[5][0], d.liveliness),
            lease=(pick(vals[5][1], d.lease[0]), pick(vals[5][2], d.lease[1])),
        )


# ------------------------------------------------------------------------------ liveliness tokens


@dataclass(frozen=True)
class Entity:
    """A node (no topic) or a publisher/subscription of a node, as its liveliness token says."""

    domain_id: int
    zid: str
    node_id: int
    entity_id: int
    kind: EntityKind
    node_name: str
    namespace: str = "/"
    enclave: str = "/"
    topic: str | None = None  # fully qualified
    ros_type: str | None = None
    type_hash: str | None = None
    qos: Qos | None = None

    def token(self) -> str:
        """The liveliness key expression that announces this entity to the ROS 2 graph."""
        chunks = [
            ADMIN_SPACE, str(self.domain_id), self.zid, str(self.node_id), str(self.entity_id),
            self.kind.value, mangle(self.enclave), mangle(self.namespace), mangle(self.node_name),
        ]  # fmt: skip
        if self.kind is not EntityKind.NODE:
            if self.topic is None or self.ros_type is None:
                raise RmwFormatError(f"a {self.kind.name} token needs a topic and a type")
            h = self.type_hash or type_hash(self.ros_type)
            chunks += [
                mangle(self.topic),
                dds_type_name(self.ros_type),
                h,
                (self.qos or Qos()).to_keyexpr(),
            ]
        if any(not c for c in chunks):
            raise RmwFormatError(f"empty chunk in liveliness token {chunks}")
        return "/".join(chunks)

    def gid(self) -> bytes:
        return gid_of(self.token())


def parse_token(token: str) -> Entity:
    """Read a liveliness token of any rmw_zenoh entity (the DDS type name is turned back to ROS)."""
    c = token.split("/")
    if len(c) < 9 or c[0] != ADMIN_SPACE or any(not x for x in c):
        raise RmwFormatError(f"not an rmw_zenoh liveliness token: {token!r}")
    try:
        kind = EntityKind(c[5])
        base = Entity(int(c[1]), c[2], int(c[3]), int(c[4]), kind, demangle(c[8]),
                      demangle(c[7]), demangle(c[6]))  # fmt: skip
    except ValueError as exc:
        raise RmwFormatError(f"token {token!r}: {exc}") from None
    if kind is EntityKind.NODE:
        return base
    if len(c) < 13:
        raise RmwFormatError(f"{kind.name} token without topic, type, hash and QoS: {token!r}")
    return replace(base, topic=demangle(c[9]), ros_type=ros_type_name(c[10]), type_hash=c[11],
                   qos=Qos.from_keyexpr(c[12]))  # fmt: skip


def ros_type_name(dds_name: str) -> str:
    """``sensor_msgs::msg::dds_::JointState_`` -> ``sensor_msgs/msg/JointState``."""
    parts = dds_name.split("::")
    if len(parts) != 4 or parts[2] != "dds_" or not parts[3].endswith("_"):
        raise RmwFormatError(f"{dds_name!r} is not a DDS type name of a ROS type")
    return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"


def gid_of(token: str) -> bytes:
    """The 16-byte GID rmw_zenoh derives from an entity's liveliness token (XXH3-128)."""
    h = xxhash.xxh3_128_intdigest(token.encode())
    return (h & (2**64 - 1)).to_bytes(8, "little") + (h >> 64).to_bytes(8, "little")


# ------------------------------------------------------------------------------ attachment


@dataclass(frozen=True)
class Attachment:
    """What rmw_zenoh attaches to every published sample."""

    sequence_number: int
    source_timestamp_ns: int
    source_gid: bytes

    def encode(self) -> bytes:
        if len(self.source_gid) != GID_SIZE:
            raise RmwFormatError(f"GID has {len(self.source_gid)} bytes, not {GID_SIZE}")
        head = _ATTACHMENT.pack(self.sequence_number, self.source_timestamp_ns, GID_SIZE)
        return head + bytes(self.source_gid)

    @classmethod
    def decode(cls, data: bytes) -> Attachment:
        if len(data) != ATTACHMENT_SIZE:
            raise RmwFormatError(f"attachment has {len(data)} bytes, not {ATTACHMENT_SIZE}")
        seq, t_ns, n = _ATTACHMENT.unpack_from(data)
        if n != GID_SIZE:
            raise RmwFormatError(f"attachment GID length prefix is {n}, not {GID_SIZE}")
        return cls(seq, t_ns, bytes(data[_ATTACHMENT.size :]))
