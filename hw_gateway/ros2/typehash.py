"""RIHS01 type hashes (REP-2011) computed from message definitions, as rosidl computes them.

A ROS 2 type hash is the SHA-256 of a JSON text of the type's description: the type itself
(name and fields, each field a type id, capacity, string capacity and nested type name) and every
type it references, sorted by name; default values are left out. The key expressions of rmw_zenoh
carry the hash, so a subscriber only matches publishers of the same type definition.

The definitions below are the ROS 2 (Jazzy) ``.msg`` texts of the types the gateway uses, fields
only. ``type_hash`` is checked in the tests against the values that rosidl generates (the rmw_zenoh
design document quotes std_msgs/String; generated C sources quote the others) and against the hash
that the rosbags library computes from its own copy of the definitions.
"""

from __future__ import annotations

import hashlib
import json
import re
from functools import cache
from typing import Any

RIHS01_PREFIX = "RIHS01_"

# fields only, in the order of the .msg files of the ROS 2 Jazzy distribution
MSG_DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/msg/String": "string data",
    "std_msgs/msg/MultiArrayDimension": "string label\nuint32 size\nuint32 stride",
    "std_msgs/msg/MultiArrayLayout": "MultiArrayDimension[] dim\nuint32 data_offset",
    "std_msgs/msg/Float64MultiArray": "MultiArrayLayout layout\nfloat64[] data",
    "sensor_msgs/msg/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort"
    ),
}

# type_description_interfaces/msg/FieldType: scalar ids; +48 fixed array, +144 unbounded sequence
_SCALAR_IDS = {
    "nested": 1, "int8": 2, "uint8": 3, "int16": 4, "uint16": 5, "int32": 6, "uint32": 7,
    "int64": 8, "uint64": 9, "float32": 10, "float64": 11, "char": 3, "bool": 15, "byte": 16,
    "string": 17, "wstring": 18, "bounded_string": 21, "bounded_wstring": 22,
}  # fmt: skip
_ARRAY, _UNBOUNDED_SEQ = 48, 144
_FIELD = re.compile(r"^(?P<base>[\w/]+)(?:<=(?P<slen>\d+))?(?P<arr>\[(?P<bound><=)?(?P<n>\d*)\])?$")


_CONSTANT = re.compile(r"^\S+\s+\w+\s*=")


class TypeDefinitionError(ValueError):
    """A message definition that the hashing cannot read."""


def _field_type(base_type: str, package: str) -> dict[str, Any]:
    m = _FIELD.match(base_type)
    if m is None:
        raise TypeDefinitionError(f"cannot read field type {base_type!r}")
    base, slen = m["base"], m["slen"]
    nested = ""
    if base in ("string", "wstring"):
        key = f"bounded_{base}" if slen else base
    elif base in _SCALAR_IDS and base != "nested":
        key = base
    else:
        key = "nested"
        pkg, _, name = base.rpartition("/")
        nested = f"{pkg or package}/msg/{name}"
    type_id, capacity = _SCALAR_IDS[key], 0
    if m["arr"]:
        if m["bound"]:
            # rosidl versions differ on a bounded sequence's capacity: not guessed here
            raise TypeDefinitionError(f"bounded sequences are not supported: {base_type!r}")
        if m["n"]:
            type_id, capacity = type_id + _ARRAY, int(m["n"])
        else:
            type_id += _UNBOUNDED_SEQ
    return {
        "type_id": type_id,
        "capacity": capacity,
        "string_capacity": int(slen) if slen else 0,
        "nested_type_name": nested,
    }


def individual_description(type_name: str, definitions: dict[str, str]) -> dict[str, Any]:
    """The description of one type (no referenced types), as type_description_interfaces has it."""
    if type_name not in definitions:
        raise TypeDefinitionError(f"no definition for {type_name!r}")
    package = type_name.split("/")[0]
    fields = []
    for line in definitions[type_name].splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or _CONSTANT.match(line):
            continue  # blank, comment or constant: constants are not part of the description
        ftype, fname = line.split()[:2]
        fields.append({"name": fname, "type": _field_type(ftype, package)})
    return {"type_name": type_name, "fields": fields}


def full_description(type_name: str, definitions: dict[str, str] | None = None) -> dict[str, Any]:
    """The type and every type it references (transitively), sorted by name."""
    defs = MSG_DEFINITIONS if definitions is None else definitions
    top = individual_description(type_name, defs)
    seen: set[str] = set()
    queue = [f["type"]["nested_type_name"] for f in top["fields"] if f["type"]["nested_type_name"]]
    while queue:
        name = queue.pop()
        if name in seen:
            continue
        seen.add(name)
        desc = individual_description(name, defs)
        queue += [
            f["type"]["nested_type_name"] for f in desc["fields"] if f["type"]["nested_type_name"]
        ]
    refs = [individual_description(n, defs) for n in sorted(seen)]
    return {"type_description": top, "referenced_type_descriptions": refs}


def hash_of_description(description: dict[str, Any]) -> str:
    """RIHS01 of a full description: SHA-256 of its JSON with rosidl's separators, keys in order."""
    text = json.dumps(description, ensure_ascii=True, allow_nan=False, separators=(", ", ": "))
    return RIHS01_PREFIX + hashlib.sha256(text.encode("utf-8")).hexdigest()


@cache
def type_hash(type_name: str) -> str:
    """RIHS01 hash of a shipped type, e.g. ``type_hash("sensor_msgs/msg/JointState")``."""
    return hash_of_description(full_description(type_name))
