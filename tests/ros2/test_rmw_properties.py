"""Round trips of rmw_zenoh's formats over generated values."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hw_gateway.ros2.cdr import JointStateData, decode_joint_state, encode_joint_state
from hw_gateway.ros2.rmw import Attachment, Entity, EntityKind, Qos, parse_token

name = st.from_regex(r"[a-z][a-z0-9_]{0,11}", fullmatch=True)
ns = st.lists(name, max_size=3).map(lambda parts: "/" + "/".join(parts))
i64 = st.integers(-(2**63), 2**63 - 1)
secs = st.integers(0, 2**31 - 1)
qos = st.builds(
    Qos, reliability=st.sampled_from([1, 2]), durability=st.sampled_from([1, 2]),
    history=st.sampled_from([1, 2]), depth=st.integers(0, 1000),
    deadline=st.tuples(secs, st.integers(0, 999_999_999)),
)  # fmt: skip


@settings(max_examples=60, deadline=None)
@given(namespace=ns, node=name, topic=name, q=qos, eid=st.integers(1, 10_000),
       kind=st.sampled_from([EntityKind.PUBLISHER, EntityKind.SUBSCRIPTION]))  # fmt: skip
def test_endpoint_tokens_round_trip(namespace, node, topic, q, eid, kind):
    fq = namespace.rstrip("/") + "/" + topic
    ent = Entity(0, "1a2b", 0, eid, kind, node, namespace, topic=fq,
                 ros_type="sensor_msgs/msg/JointState", qos=q)  # fmt: skip
    back = parse_token(ent.token())
    assert back.topic == fq and back.namespace == namespace and back.qos == q
    assert back.token() == ent.token()


@settings(max_examples=60, deadline=None)
@given(seq=i64, t_ns=i64, gid=st.binary(min_size=16, max_size=16))
def test_attachments_round_trip(seq, t_ns, gid):
    assert Attachment.decode(Attachment(seq, t_ns, gid).encode()) == Attachment(seq, t_ns, gid)


@settings(max_examples=40, deadline=None)
@given(
    names=st.lists(name, max_size=6, unique=True),
    stamp=st.integers(0, (2**31 - 1) * 1_000_000_000),  # builtin_interfaces/Time.sec is int32
    frame=st.text(max_size=8).filter(lambda s: "\x00" not in s),
)
def test_joint_states_round_trip(names, stamp, frame):
    n = len(names)
    vals = np.linspace(-1.0, 1.0, n)
    d = JointStateData(stamp, tuple(names), vals, vals * 2, vals * 3, frame)
    back = decode_joint_state(encode_joint_state(d))
    assert back.name == d.name and back.stamp_ns == d.stamp_ns and back.frame_id == frame
    np.testing.assert_array_equal(back.effort, d.effort)
