"""Bad data from the robot side is refused with a named error, never acted on; the gateway holds."""

from __future__ import annotations

import time

import numpy as np
import pytest
import zenoh

from hw_gateway.contract import Code
from hw_gateway.core import GatewayCore
from hw_gateway.ros2.cdr import encode_float64_array
from hw_gateway.ros2.node import RosNode, zenoh_config
from hw_gateway.safety import Arbiter

FAULT_AT_S = 0.03  # three lock-step periods after the start: the robot is active by then


def _active_then_fault(plant, periods: int = 6):
    """Activate, then step the robot past the fault time; returns the read results after it."""
    assert plant.configure().ok
    assert plant.activate().ok
    first = plant.read()
    assert first.result.ok
    l0 = first.reading.length_mm
    results = []
    for _ in range(periods):
        plant.write(l0)
        plant.advance()
        results.append(plant.read())
    return first, results


@pytest.mark.parametrize(
    ("fault", "error"),
    [
        ("nan", "NonFiniteError"),
        ("unknown_name", "UnknownNamesError"),
        ("wrong_length", "WrongLengthError"),
        ("backwards", "StaleDataError"),
        ("garbage", "UndecodableError"),
    ],
)
def test_bad_frames_are_refused_by_name(start_robot, make_gateway, fault, error):
    start_robot(faults=[{"kind": fault, "at_s": FAULT_AT_S}])
    plant = make_gateway()
    _, results = _active_then_fault(plant)
    bad = [r for r in results if not r.result.ok]
    assert bad, f"fault {fault} was never refused"
    assert all(r.reading is None for r in bad), "a refused frame still produced a reading"
    assert all(error in r.result.reason for r in bad)
    assert plant.refusals[error] >= len(bad)
    assert results[0].result.ok, "frames before the fault are good"


def test_silence_is_stale_data(start_robot, make_gateway):
    start_robot(faults=[{"kind": "silence", "at_s": FAULT_AT_S}])
    plant = make_gateway(stale_after_s=0.05, advance_timeout_s=0.1)
    _, results = _active_then_fault(plant)
    assert not results[-1].result.ok and "StaleDataError" in results[-1].result.reason
    assert plant.refusals["StaleDataError"] >= 1


def test_gateway_core_holds_its_last_good_reading(start_robot, make_gateway, elbow1):
    # a real-time robot: its clock runs without commands, the NaN starts 0.3 s after its start
    emu = start_robot(lockstep=False, faults=[{"kind": "nan", "at_s": 0.3}])
    plant = make_gateway()
    core = GatewayCore(elbow1, plant, Arbiter.for_control(elbow1.control, 0.5), source="hw")
    core.start()
    robot_t0_ns = emu._t0_ns  # the robot's stamp of its twin time 0
    for _ in range(80):
        core.step()
        if core.errors["read:error"] >= 3:
            break
    assert core.errors["read:error"] >= 3, dict(core.errors)
    assert np.all(np.isfinite(core.reading.tension_n)), "a NaN reading got through"
    robot_t_ns = plant.time_origin_ns + core.reading.t_ns - robot_t0_ns
    assert robot_t_ns < 0.3e9, "the held reading is the last one before the fault"
    assert "NonFiniteError" in plant.refusals


def test_the_robot_ignores_bad_targets(start_robot, router, elbow1):
    emu = start_robot()
    before = emu.twin.read().reading.length_mm.copy()
    with zenoh.open(zenoh_config("client", router)) as s:
        node = RosNode(s, "rogue", "/elbow1")
        pub = node.publisher("muscle_length_targets", "std_msgs/msg/Float64MultiArray")
        for payload in (
            encode_float64_array(np.ones(elbow1.M + 1)),
            encode_float64_array(np.array([np.nan] * elbow1.M)),
            b"\x00\x01\x00\x00\xff",
        ):
            pub.publish(payload)
        deadline = time.monotonic() + 2.0
        while sum(emu.ignored.values()) < 3 and time.monotonic() < deadline:
            time.sleep(0.02)
        node.close()
    assert emu.ignored == {"WrongLengthError": 1, "NonFiniteError": 1, "CdrDecodeError": 1}
    np.testing.assert_array_equal(emu.twin.read().reading.length_mm, before)


def test_commands_are_refused_while_inactive(start_robot, make_gateway, elbow1):
    emu = start_robot()
    plant = make_gateway()
    assert plant.configure().ok
    frames = emu.frames
    assert plant.write(np.zeros(elbow1.M)).code is Code.REFUSED_STATE
    assert emu.frames == frames


def test_advance_still_paces_the_loop_while_frames_are_refused(start_robot, make_gateway, elbow1):
    start_robot(lockstep=False, faults=[{"kind": "nan", "at_s": 0.0}])
    plant = make_gateway()
    assert plant.configure().ok and plant.activate().ok
    assert not plant.read().result.ok
    t0 = time.monotonic()
    for _ in range(10):
        assert plant.advance().ok
        assert "NonFiniteError" in plant.read().result.reason
    assert time.monotonic() - t0 > 8 * elbow1.control.period_s, "advance spun without waiting"


def test_frames_from_another_publisher_are_refused(start_robot, make_gateway, router, elbow1):
    from hw_gateway.ros2.cdr import JointStateData, encode_joint_state

    start_robot(lockstep=False)
    plant = make_gateway()
    assert plant.configure().ok and plant.activate().ok
    with zenoh.open(zenoh_config("client", router)) as s:
        node = RosNode(s, "impostor", "/elbow1")
        pub = node.publisher("muscle_states", "sensor_msgs/msg/JointState")
        fake = JointStateData(time.time_ns(), tuple(elbow1.muscle_names), np.zeros(elbow1.M),
                              np.zeros(0), np.full(elbow1.M, 99.0))  # fmt: skip
        refused = 0
        for _ in range(30):
            pub.publish(encode_joint_state(fake))
            rr = plant.read()
            refused += "ForeignSourceError" in rr.result.reason
            assert rr.reading is None or np.all(rr.reading.tension_n != 99.0)
            time.sleep(0.002)
        node.close()
    assert refused >= 1 and plant.refusals["ForeignSourceError"] == refused


def test_a_failed_configure_can_be_retried(start_robot, make_gateway):
    plant = make_gateway(activate_timeout_s=0.2)
    assert not plant.configure().ok
    start_robot()
    assert plant.configure().ok and plant.activate().ok


def test_a_restarted_robot_needs_a_new_activation(start_robot, make_gateway):
    first = start_robot(lockstep=False)
    plant = make_gateway()
    assert plant.configure().ok and plant.activate().ok and plant.read().result.ok
    first.stop()
    start_robot(lockstep=False)  # a new process: new zenoh id, new GID, new clock
    time.sleep(0.1)  # the new robot's frames are flowing
    # until the old robot's withdrawal reaches the gateway (under load it can come after the
    # new robot's first frames) those frames are refused as another publisher's; either way
    # none is taken, and the departure is named once it arrives
    reasons = []
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        rr = plant.read()
        assert not rr.result.ok, "frames of the restarted robot were taken unchecked"
        reasons.append(rr.result.reason)
        if "left the ROS graph" in rr.result.reason:
            break
        assert "ForeignSourceError" in rr.result.reason, rr.result.reason
        time.sleep(0.02)
    assert "left the ROS graph" in reasons[-1], reasons[-3:]
    for _ in range(5):  # and it stays refused until a new activation
        rr = plant.read()
        assert not rr.result.ok and "left the ROS graph" in rr.result.reason
    assert plant.deactivate().ok and plant.activate().ok
    assert plant.advance().ok and plant.read().result.ok


def test_a_robot_that_leaves_the_graph_is_refused_at_once(start_robot, make_gateway):
    robot = start_robot(lockstep=False)
    plant = make_gateway(stale_after_s=5.0)  # staleness alone would take 5 s
    assert plant.configure().ok and plant.activate().ok and plant.read().result.ok
    assert len(plant._watchers) == 2, "the robot's publisher tokens were found by their GID"
    t0 = time.monotonic()
    robot.stop()
    while "left the ROS graph" not in plant.read().result.reason:
        assert time.monotonic() - t0 < 1.0, "the departure was not noticed"
        time.sleep(0.005)
    assert plant.refusals["StaleDataError"] >= 1
