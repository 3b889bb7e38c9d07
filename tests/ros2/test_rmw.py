"""rmw_zenoh wire conventions against the examples of rmw_zenoh's design document."""

from __future__ import annotations

import pytest
import xxhash
import zenoh.ext

from hw_gateway.ros2.rmw import (
    ATTACHMENT_SIZE,
    Attachment,
    Entity,
    EntityKind,
    Qos,
    RmwFormatError,
    dds_type_name,
    fully_qualified,
    gid_of,
    parse_token,
    ros_type_name,
    topic_key,
)

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
STRING_DDS = "std_msgs::msg::dds_::String_"


def test_topic_keys_of_the_design_document() -> None:
    assert (
        topic_key(0, "/chatter", "std_msgs/msg/String") == f"0/chatter/{STRING_DDS}/{STRING_HASH}"
    )
    assert (
        topic_key(0, fully_qualified("chatter", "/robot1"), "std_msgs/msg/String")
        == f"0/robot1/chatter/{STRING_DDS}/{STRING_HASH}"
    )


def test_dds_type_names_round_trip() -> None:
    assert dds_type_name("sensor_msgs/msg/JointState") == "sensor_msgs::msg::dds_::JointState_"
    assert (
        ros_type_name("example_interfaces::srv::dds_::AddTwoInts_")
        == "example_interfaces/srv/AddTwoInts"
    )
    with pytest.raises(RmwFormatError):
        dds_type_name("JointState")
    with pytest.raises(RmwFormatError):
        ros_type_name("std_msgs::msg::String")


def test_relative_and_bad_topic_names() -> None:
    assert fully_qualified("/abs/t", "/ns") == "/abs/t"
    assert fully_qualified("muscles/state", "/") == "/muscles/state"
    for bad in ("a//b", "/x/", ""):
        with pytest.raises(RmwFormatError):
            fully_qualified(bad, "/")


def test_node_token_of_the_design_document() -> None:
    zid = "aac3178e146ba6f1fc6e6a4085e77f21"
    node = Entity(2, zid, 0, 0, EntityKind.NODE, "listener")
    assert node.token() == f"@ros2_lv/2/{zid}/0/0/NN/%/%/listener"
    assert parse_token(node.token()) == node


@pytest.mark.parametrize(
    ("zid", "kind", "node", "depth", "qos_text"),
    [
        (
            "aac3178e146ba6f1fc6e6a4085e77f21",
            EntityKind.SUBSCRIPTION,
            "listener",
            10,
            "::,10:,:,:,,",
        ),
        ("8b20917502ee955ac4476e0266340d5c", EntityKind.PUBLISHER, "talker", 7, "::,7:,:,:,,"),
    ],
)
def test_endpoint_tokens_of_the_design_document(
    zid: str, kind: EntityKind, node: str, depth: int, qos_text: str
) -> None:
    ent = Entity(
        2,
        zid,
        0,
        10,
        kind,
        node,
        topic="/chatter",
        ros_type="std_msgs/msg/String",
        qos=Qos(depth=depth),
    )
    head = f"@ros2_lv/2/{zid}/0/10/{kind.value}/%/%/{node}"
    expected = f"{head}/%chatter/{STRING_DDS}/{STRING_HASH}/{qos_text}"
    assert ent.token() == expected
    back = parse_token(expected)
    assert back.topic == "/chatter" and back.ros_type == "std_msgs/msg/String"
    assert back.qos == Qos(depth=depth) and back.type_hash == STRING_HASH


def test_qos_non_defaults_and_the_explicit_form() -> None:
    q = Qos(reliability=2, durability=1, history=2, depth=5, deadline=(1, 500))
    assert q.to_keyexpr() == "2:1:2,5:1,500:,:,,"
    assert Qos.from_keyexpr(q.to_keyexpr()) == q
    # every component written out, as older rmw_zenoh headers document it
    full = Qos.from_keyexpr("1:2:1,10:0,0:60,3000:1,0,0")
    assert (full.depth, full.deadline, full.lifespan, full.lease) == (
        10,
        (0, 0),
        (60, 3000),
        (0, 0),
    )
    for bad in ("::,10", "::,10:,:,:,", "x::,:,:,:,,"):
        with pytest.raises(RmwFormatError):
            Qos.from_keyexpr(bad)


def test_namespaced_node_mangles_every_slash() -> None:
    ent = Entity(
        0,
        "1f",
        3,
        4,
        EntityKind.PUBLISHER,
        "driver",
        namespace="/robots/elbow",
        topic="/robots/elbow/muscles",
        ros_type="std_msgs/msg/String",
    )
    chunks = ent.token().split("/")
    assert chunks[7:10] == ["%robots%elbow", "driver", "%robots%elbow%muscles"]
    assert parse_token(ent.token()).namespace == "/robots/elbow"


def test_gid_is_xxh3_128_of_the_token_low_half_first() -> None:
    token = (
        "@ros2_lv/0/1f/0/1/MP/%/%/n/%t/std_msgs::msg::dds_::String_/" + STRING_HASH + "/::,:,:,:,,"
    )
    digest = xxhash.xxh3_128_digest(token.encode())  # big-endian: high half first
    assert gid_of(token) == digest[8:][::-1] + digest[:8][::-1]
    assert len(gid_of(token)) == 16 and gid_of(token) != gid_of(token + "x")


def test_attachment_layout_by_hand_and_against_zenoh_serializer() -> None:
    gid = bytes(range(16))
    att = Attachment(1, 1_700_000_000_123_456_789, gid)
    raw = att.encode()
    assert len(raw) == ATTACHMENT_SIZE == 33
    assert raw[:8] == (1).to_bytes(8, "little")
    assert raw[8:16] == (1_700_000_000_123_456_789).to_bytes(8, "little")
    assert raw[16] == 16 and raw[17:] == gid
    ref = zenoh.ext.z_serialize(
        (zenoh.ext.Int64(1), zenoh.ext.Int64(1_700_000_000_123_456_789), gid)
    )
    assert raw == ref.to_bytes()
    assert Attachment.decode(raw) == att


def test_malformed_attachments_are_refused() -> None:
    raw = Attachment(3, 4, bytes(16)).encode()
    for bad in (raw[:-1], raw + b"\x00", raw[:16] + b"\x0f" + raw[17:]):
        with pytest.raises(RmwFormatError):
            Attachment.decode(bad)
    with pytest.raises(RmwFormatError):
        Attachment(1, 2, bytes(15)).encode()


def test_tokens_refuse_what_rmw_zenoh_refuses() -> None:
    for bad in (
        "@ros2_lv/0/z/0/0/NN/%/%",
        "@other/0/z/0/0/NN/%/%/n",
        "@ros2_lv/0/z/0/0/XX/%/%/n",
        "@ros2_lv/0/z/0/1/MP/%/%/n/%t",
    ):
        with pytest.raises(RmwFormatError):
            parse_token(bad)
    with pytest.raises(RmwFormatError):
        Entity(0, "z", 0, 1, EntityKind.PUBLISHER, "n").token()
