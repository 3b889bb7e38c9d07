"""The ros2 backend and the emulated robot over a real loopback zenoh router."""

from __future__ import annotations

import time

import numpy as np
import pytest
import zenoh

from hw_gateway.contract import Code, Lifecycle
from hw_gateway.ros2.cdr import FLOAT64_MULTI_ARRAY, JOINT_STATE, encode_float64_array, typestore
from hw_gateway.ros2.node import RosNode, ros_graph, zenoh_config
from hw_gateway.ros2.rmw import Attachment, gid_of, topic_key
from hw_gateway.ros2.typehash import type_hash
from schemas import load_robot

JS_DDS = "sensor_msgs::msg::dds_::JointState_"


def _active(plant):
    assert plant.configure().ok
    res = plant.activate()
    assert res.ok, res.reason
    return plant


def test_driver_tokens_keys_and_attachments_on_the_wire(start_robot, router):
    emu = start_robot()
    zid = emu.node.zid
    with zenoh.open(zenoh_config("client", router)) as s:
        tokens = {
            str(r.ok.key_expr) for r in s.liveliness().get("@ros2_lv/0/**", timeout=1.0) if r.ok
        }
        pub = (f"@ros2_lv/0/{zid}/0/1/MP/%/%elbow1/muscle_driver/%elbow1%muscle_states/{JS_DDS}/"
               f"{type_hash(JOINT_STATE)}/::,10:,:,:,,")  # fmt: skip
        assert f"@ros2_lv/0/{zid}/0/0/NN/%/%elbow1/muscle_driver" in tokens
        assert pub in tokens
        key = f"0/elbow1/muscle_states/{JS_DDS}/{type_hash(JOINT_STATE)}"
        assert key == topic_key(0, "/elbow1/muscle_states", JOINT_STATE)
        got = []
        sub = s.declare_subscriber(key, lambda smp: got.append(smp))
        # bounded, but generous: on a loaded machine the subscription takes a while to reach the
        # robot's router, and the loop ends as soon as three frames are in
        deadline = time.monotonic() + 10.0
        while len(got) < 3 and time.monotonic() < deadline:
            time.sleep(0.02)
        sub.undeclare()
    assert len(got) >= 3
    atts = [Attachment.decode(g.attachment.to_bytes()) for g in got]
    assert all(a.source_gid == gid_of(pub) for a in atts)
    seqs = [a.sequence_number for a in atts]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    assert all(abs(a.source_timestamp_ns - time.time_ns()) < 10e9 for a in atts)
    msg = typestore().deserialize_cdr(got[-1].payload.to_bytes(), JOINT_STATE)
    assert list(msg.name) == load_robot("elbow1").muscle_names
    reading = emu.twin.read().reading
    np.testing.assert_allclose(np.asarray(msg.position) * 1000.0, reading.length_mm)
    np.testing.assert_allclose(msg.effort, reading.tension_n)


def test_gateway_joins_the_graph(start_robot, make_gateway, router):
    start_robot()
    plant = _active(make_gateway())
    with zenoh.open(zenoh_config("client", router)) as s:
        graph = ros_graph(s)
    mine = {(e.kind.value, e.topic) for e in graph if e.node_name == "rmae_gateway"}
    assert mine == {("NN", None), ("MS", "/elbow1/muscle_states"), ("MS", "/elbow1/joint_states"),
                    ("MP", "/elbow1/muscle_length_targets")}  # fmt: skip
    assert plant.state is Lifecycle.ACTIVE


def test_units_are_converted_once_each_way(start_robot, make_gateway, elbow1):
    emu = start_robot()
    plant = _active(make_gateway())
    r = plant.read().reading
    twin = emu.twin.read().reading
    np.testing.assert_allclose(r.length_mm, twin.length_mm)
    np.testing.assert_allclose(r.tension_n, twin.tension_n)
    np.testing.assert_allclose(r.theta_rad, twin.theta_rad)
    target_mm = twin.length_mm + np.arange(1.0, elbow1.M + 1)
    assert plant.write(target_mm).ok and plant.advance().ok
    np.testing.assert_allclose(emu.twin.read().reading.length_mm, target_mm)  # mirror twin
    np.testing.assert_allclose(plant.read().reading.length_mm, target_mm)


def test_joint_state_commands(start_robot, make_gateway, elbow1):
    emu = start_robot(command_type=JOINT_STATE)
    plant = _active(make_gateway(command_type=JOINT_STATE))
    target = plant.read().reading.length_mm - 2.0
    assert plant.write(target).ok and plant.advance().ok
    np.testing.assert_allclose(emu.twin.read().reading.length_mm, target)


def test_gateway_side_length_offset_reaches_the_robot_in_its_frame(
    start_robot, make_gateway, elbow1
):
    emu = start_robot()
    plant = _active(make_gateway())
    number = elbow1.rupturable[0]
    i = elbow1.muscle_index(number)
    raw = plant.read().reading.length_mm.copy()
    assert plant.set_length_offset(number, raw[i] + 30.0).ok
    seen = plant.read().reading.length_mm
    assert seen[i] == pytest.approx(raw[i] + 30.0)
    assert plant.write(seen).ok and plant.advance().ok
    np.testing.assert_allclose(emu.twin.read().reading.length_mm, raw)  # the robot did not move


def test_refuses_to_activate_a_different_robot(start_robot, make_gateway):
    start_robot(spec=load_robot("arm5"), namespace="/elbow1")
    plant = make_gateway()
    assert plant.configure().ok
    res = plant.activate()
    assert res.code is Code.ERROR and "DescriptionMismatchError" in res.reason
    assert "10 muscles" in res.reason and plant.state is Lifecycle.INACTIVE
    assert plant.write(np.zeros(3)).code is Code.REFUSED_STATE


def test_refuses_renamed_muscles(start_robot, make_gateway, elbow1):
    start_robot(muscle_names=["flexor", "extensor", "spare"])
    plant = make_gateway()
    assert plant.configure().ok
    res = plant.activate()
    assert not res.ok and "DescriptionMismatchError" in res.reason
    assert plant.refusals["DescriptionMismatchError"] == 1


def test_refuses_a_robot_publishing_another_type(router, make_gateway):
    with zenoh.open(zenoh_config("client", router)) as s:
        node = RosNode(s, "odd_driver", "/elbow1")
        pub = node.publisher("muscle_states", FLOAT64_MULTI_ARRAY)
        pub.publish(encode_float64_array(np.ones(3)))
        plant = make_gateway(activate_timeout_s=0.5)
        res = plant.configure()
        node.close()
    assert res.code is Code.ERROR and "DescriptionMismatchError" in res.reason
    assert "Float64MultiArray" in res.reason


def test_no_robot_means_no_configure(make_gateway):
    plant = make_gateway(namespace="/nobody", activate_timeout_s=0.3)
    res = plant.configure()
    assert res.code is Code.ERROR and "StaleDataError" in res.reason
    assert plant.state is Lifecycle.UNCONFIGURED


def test_domains_are_kept_apart(start_robot, make_gateway):
    start_robot(domain_id=7)
    res = make_gateway(activate_timeout_s=0.3).configure()
    assert res.code is Code.ERROR and "StaleDataError" in res.reason
    assert make_gateway(domain_id=7).configure().ok


def test_plant_time_starts_at_the_first_frame_or_keeps_the_robot_epoch(start_robot, make_gateway):
    start_robot()
    p = _active(make_gateway())
    assert p.read().reading.t_ns == 0 and p.time_origin_ns > 1.6e18
    q = _active(make_gateway(time_origin="robot"))
    assert q.read().reading.t_ns == p.time_origin_ns + p.read().reading.t_ns
