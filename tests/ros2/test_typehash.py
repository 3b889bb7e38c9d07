"""RIHS01 hashes computed here equal rosidl's generated values and the rosbags library's."""

from __future__ import annotations

import pytest

from hw_gateway.ros2.cdr import typestore
from hw_gateway.ros2.typehash import (
    MSG_DEFINITIONS,
    TypeDefinitionError,
    full_description,
    hash_of_description,
    type_hash,
)

# Values rosidl generates (ROS 2 Jazzy): std_msgs/String is quoted in rmw_zenoh's design document;
# the others appear in rosidl_generator_c's *__description.c files of public ROS 2 build trees.
ROSIDL = {
    "std_msgs/msg/String": ("df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"),
    "builtin_interfaces/msg/Time": (
        "b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197"
    ),
    "sensor_msgs/msg/JointState": (
        "a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
    ),
    "std_msgs/msg/Float64MultiArray": (
        "1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f"
    ),
}


@pytest.mark.parametrize("name", sorted(ROSIDL))
def test_hash_equals_rosidl_generated_value(name: str) -> None:
    assert type_hash(name) == "RIHS01_" + ROSIDL[name]


@pytest.mark.parametrize("name", sorted(MSG_DEFINITIONS))
def test_hash_equals_rosbags(name: str) -> None:
    assert type_hash(name) == typestore().hash_rihs01(name)


def test_references_are_transitive_and_sorted() -> None:
    d = full_description("sensor_msgs/msg/JointState")
    names = [r["type_name"] for r in d["referenced_type_descriptions"]]
    assert names == ["builtin_interfaces/msg/Time", "std_msgs/msg/Header"]
    field = d["type_description"]["fields"][1]
    assert field == {
        "name": "name",
        "type": {"type_id": 161, "capacity": 0, "string_capacity": 0, "nested_type_name": ""},
    }


def test_a_changed_definition_changes_the_hash() -> None:
    defs = dict(MSG_DEFINITIONS, **{"std_msgs/msg/String": "string text"})
    assert hash_of_description(full_description("std_msgs/msg/String", defs)) != type_hash(
        "std_msgs/msg/String"
    )


def test_fixed_arrays_and_bounded_strings() -> None:
    defs = {"p/msg/A": "float64[3] v\nstring<=8 s\nbyte b\n# comment\nint32 X=1\nint32 Y = 2"}
    fields = full_description("p/msg/A", defs)["type_description"]["fields"]
    assert [f["type"]["type_id"] for f in fields] == [59, 21, 16]
    assert fields[0]["type"]["capacity"] == 3 and fields[1]["type"]["string_capacity"] == 8


def test_unreadable_definitions_are_refused() -> None:
    for text in ("float64[<=3] v", "float64[ v"):
        with pytest.raises(TypeDefinitionError):
            full_description("p/msg/A", {"p/msg/A": text})
    with pytest.raises(TypeDefinitionError):
        full_description("p/msg/Unknown", {})
