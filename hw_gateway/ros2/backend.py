"""The ``ros2`` backend: a ROS 2 robot driver reached over rmw_zenoh, behind the Plant contract.

The robot publishes its muscles as sensor_msgs/JointState (name = muscle names, position = length
[m], effort = tension [N]) and, when it measures them, its joint angles as a second JointState; it
subscribes to length targets [m] (std_msgs/Float64MultiArray in RobotSpec muscle order, or a
JointState with names). It runs its own stiffness control. This backend joins the robot's ROS graph
as node ``rmae_gateway`` with the liveliness tokens rmw_zenoh uses, checks at ``activate`` that the
robot is the one the RobotSpec describes, and then refuses, with a named error and no action, every
reading that is malformed, foreign or stale (``read`` returns a failed result and the gateway
holds). ``advance`` waits for the robot's next frame: real time on hardware, lock-step with an
emulator run in that mode.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np
import zenoh

from hw_gateway.contract import OK, Code, Plant, Reading, Result
from hw_gateway.ros2 import mapping as mp
from hw_gateway.ros2.cdr import (
    FLOAT64_MULTI_ARRAY,
    JOINT_STATE,
    CdrDecodeError,
    JointStateData,
    decode_joint_state,
    encode_float64_array,
    encode_joint_state,
)
from hw_gateway.ros2.config import Ros2Config
from hw_gateway.ros2.node import (
    LatestSample,
    RosNode,
    RosSample,
    ros_graph,
    watch_departure,
    zenoh_config,
)
from hw_gateway.ros2.rmw import Entity, EntityKind, fully_qualified
from hw_gateway.ros2.typehash import type_hash
from schemas.robot import RobotSpec

__all__ = ["Ros2Config", "Ros2Plant"]
log = logging.getLogger("hw_gateway.ros2")


class Ros2Plant(Plant):
    """The gateway's side of a ROS 2 robot: no sim controls, physical units, named refusals."""

    def __init__(self, spec: RobotSpec, config: Ros2Config | None = None) -> None:
        super().__init__(spec)
        self.config = config or Ros2Config()
        self.refusals: Counter[str] = Counter()
        self._session: zenoh.Session | None = None
        self._node: RosNode | None = None
        self._muscles, self._joints = LatestSample(), LatestSample()
        self._offset_mm = np.zeros(spec.M)
        self._raw_length_mm: np.ndarray | None = None
        self._last_stamp_ns = -1  # of the last good frame: ordering
        self._seen_stamp_ns = -1  # of the last frame read, good or not: what advance waits past
        self._read_count = 0
        self._last_cmd: bytes | None = None
        self._sent_since_advance = False
        self._robot_gids: dict[str, bytes] = {}
        self.time_origin_ns = 0  # robot stamp that is plant time 0
        self._graph: list[Entity] = []
        self._watchers: list[Any] = []
        self._gone: set[str] = set()  # tokens of checked publishers that left the graph

    # --- lifecycle ---------------------------------------------------------------------------
    def _do_configure(self) -> Result:
        c = self.config
        self._muscles, self._joints = LatestSample(), LatestSample()
        conf = zenoh_config(c.zenoh_mode, c.zenoh_connect)
        try:
            self._session = zenoh.open(conf)
        except Exception as exc:  # zenoh raises ZError; the contract wants a value
            return Result(Code.ERROR, f"cannot open a zenoh session to {c.zenoh_connect}: {exc}")
        ns = c.ns(self.spec)
        self._node = RosNode(self._session, c.node_name, ns, c.domain_id)
        self._node.subscription(c.muscle_state_topic, JOINT_STATE, self._muscles.put)
        if c.joint_state_topic is not None:
            self._node.subscription(c.joint_state_topic, JOINT_STATE, self._joints.put)
        self._cmd = self._node.publisher(c.command_topic, c.command_type)
        res = self._named(self._await_frames)
        if not res.ok:
            self._do_shutdown()  # a later configure starts from scratch
        return res

    def _do_activate(self) -> Result:
        # a robot that restarted must be checked again: forget its clock and its identity
        self._last_stamp_ns = self._seen_stamp_ns = -1
        self._robot_gids = {}
        self._last_cmd = None  # a target from before a deactivation is never re-sent
        self._drop_watchers()
        return self._named(self._check_graph, self._check_description, self._await_command_match)

    def _named(self, *steps: Callable[[], None]) -> Result:
        """Run checks; a RobotInputError becomes a failed result that names it."""
        try:
            for step in steps:
                step()
        except mp.RobotInputError as exc:
            self.refusals[type(exc).__name__] += 1
            log.warning("%s", exc)
            return Result(Code.ERROR, str(exc))
        return OK

    def _drop_watchers(self) -> None:
        for w in self._watchers:
            w.undeclare()
        self._watchers.clear()
        self._gone.clear()

    def _do_shutdown(self) -> None:
        self._drop_watchers()
        if self._node is not None:
            self._node.close()
        if self._session is not None:
            self._session.close()  # type: ignore[no-untyped-call]
        self._node = self._session = None

    def _topic(self, name: str) -> str:
        return fully_qualified(name, self.config.ns(self.spec))

    def _check_graph(self) -> None:
        """Publishers of our topics with another type (or type hash) are a different robot."""
        assert self._session is not None
        wanted = {self._topic(self.config.muscle_state_topic): JOINT_STATE}
        if self.config.joint_state_topic is not None:
            wanted[self._topic(self.config.joint_state_topic)] = JOINT_STATE
        self._graph = ros_graph(self._session, self.config.domain_id, timeout_s=0.5)
        for ent in self._graph:
            if ent.kind is not EntityKind.PUBLISHER or ent.topic not in wanted:
                continue
            want = wanted[ent.topic]
            if ent.ros_type != want or ent.type_hash != type_hash(want):
                raise mp.DescriptionMismatchError(
                    ent.topic, f"robot publishes {ent.ros_type} {ent.type_hash}, expected {want}"
                )

    def _await_frames(self) -> None:
        c = self.config
        waits = [(self._muscles, c.muscle_state_topic)]
        if c.joint_state_topic is not None:
            waits.append((self._joints, c.joint_state_topic))
        for latest, name in waits:
            if not latest.wait_beyond(0, c.activate_timeout_s):
                self._check_graph()  # a robot publishing another type says so more clearly
                raise mp.StaleDataError(
                    self._topic(name), f"no message in {c.activate_timeout_s} s"
                )
        if c.time_origin == "first_frame":
            first = self._decode(self._muscles.sample, self._topic(c.muscle_state_topic))
            self.time_origin_ns = first.stamp_ns

    def _check_description(self) -> None:
        c = self.config
        topic = self._topic(c.muscle_state_topic)
        self._remember_source(self._muscles, topic)
        if c.joint_state_topic is not None:
            self._remember_source(self._joints, self._topic(c.joint_state_topic))
        names, expected = (
            list(self._decode(self._muscles.sample, topic).name),
            self.spec.muscle_names,
        )
        if sorted(names) != sorted(expected):
            raise mp.DescriptionMismatchError(
                topic, f"robot has {len(names)} muscles {names}, RobotSpec {self.spec.name} has "
                f"{len(expected)} {expected}"
            )  # fmt: skip
        if c.joint_state_topic is not None:
            jt = self._topic(c.joint_state_topic)
            jnames = list(self._decode(self._joints.sample, jt).name)
            if sorted(jnames) != sorted(self.spec.joint_names):
                raise mp.DescriptionMismatchError(
                    jt, f"robot joints {jnames}, RobotSpec has {self.spec.joint_names}"
                )

    def _remember_source(self, latest: LatestSample, topic: str) -> None:
        """From now on only the publisher that was checked may feed this topic.

        When the graph holds that publisher's token (its GID is the hash of the token), its
        withdrawal is watched: a robot that leaves is refused at once, not only once stale.
        """
        if latest.sample is None or self._session is None:
            return
        gid = latest.sample.attachment.source_gid
        self._robot_gids[topic] = gid
        for ent in self._graph:
            if ent.kind is EntityKind.PUBLISHER and ent.topic == topic and ent.gid() == gid:
                self._watchers.append(watch_departure(self._session, ent.token(), self._gone.add))
                return
        log.warning("%s: no liveliness token matches the robot's GID %s", topic, gid.hex())

    def _own(self, sample: RosSample, topic: str) -> RosSample:
        if self._gone:
            raise mp.StaleDataError(
                topic, f"the robot left the ROS graph ({sorted(self._gone)[0]})"
            )
        gid = self._robot_gids.get(topic)
        if gid is not None and sample.attachment.source_gid != gid:
            raise mp.ForeignSourceError(
                topic, f"frame from publisher {sample.attachment.source_gid.hex()}, "
                f"the robot activated is {gid.hex()}"
            )  # fmt: skip
        return sample

    def _await_command_match(self) -> None:
        deadline = time.monotonic() + self.config.activate_timeout_s
        while not self._cmd.matched:  # a command put before the robot matches would be lost
            if time.monotonic() > deadline:
                raise mp.StaleDataError(self._cmd.entity.topic or "", "robot never subscribed")
            time.sleep(0.01)

    # --- loop --------------------------------------------------------------------------------
    def _decode(self, sample: RosSample | None, topic: str) -> JointStateData:
        if sample is None:
            raise mp.StaleDataError(topic, "nothing received yet")
        try:
            return decode_joint_state(sample.payload)
        except CdrDecodeError as exc:
            raise mp.UndecodableError(topic, str(exc)) from None

    def _fresh(self, sample: RosSample | None, topic: str) -> RosSample:
        if sample is None:
            raise mp.StaleDataError(topic, "nothing received yet")
        age_s = (time.monotonic_ns() - sample.received_ns) * 1e-9
        if age_s > self.config.stale_after_s:
            raise mp.StaleDataError(topic, f"last message is {age_s:.3f} s old")
        return sample

    def _do_read(self) -> Reading:
        try:
            return self._checked_reading()
        except mp.RobotInputError as exc:
            self.refusals[type(exc).__name__] += 1
            log.warning("%s", exc)
            raise

    def _checked_reading(self) -> Reading:
        c = self.config
        topic = self._topic(c.muscle_state_topic)
        latest, self._read_count = self._muscles.snapshot()
        sample = self._own(self._fresh(latest, topic), topic)
        msg = self._decode(sample, topic)
        self._seen_stamp_ns = msg.stamp_ns
        state = mp.muscle_state_from_ros(topic, msg, self.spec)
        if msg.stamp_ns < self._last_stamp_ns:
            raise mp.StaleDataError(
                topic, f"stamp went back {self._last_stamp_ns - msg.stamp_ns} ns"
            )
        theta = None
        if c.joint_state_topic is not None:
            jt = self._topic(c.joint_state_topic)
            # the angles of the same period come on their own topic: give them one period
            self._joints.wait_until(lambda smp: _stamp(smp) >= msg.stamp_ns, self.period_s)
            jmsg = self._decode(self._own(self._fresh(self._joints.sample, jt), jt), jt)
            theta = mp.joint_angles_from_ros(jt, jmsg, self.spec)
        if msg.stamp_ns < self.time_origin_ns:
            raise mp.StaleDataError(topic, "stamp before the first frame the gateway saw")
        self._last_stamp_ns = msg.stamp_ns
        self._raw_length_mm = state.length_mm
        t_ns = msg.stamp_ns - self.time_origin_ns
        return Reading(t_ns, theta, state.tension_n, state.length_mm + self._offset_mm)

    def _do_write(self, l_ref_mm: np.ndarray) -> None:
        target_m = mp.length_targets_to_ros(l_ref_mm - self._offset_mm)
        if self.config.command_type == FLOAT64_MULTI_ARRAY:
            payload = encode_float64_array(target_m, label="muscle_length_target_m")
        else:
            empty = np.zeros(0)
            msg = JointStateData(
                time.time_ns(), tuple(self.spec.muscle_names), target_m, empty, empty
            )
            payload = encode_joint_state(msg)
        self._cmd.publish(payload)
        self._last_cmd, self._sent_since_advance = payload, True

    def _do_advance(self) -> Result:
        """Wait for the robot's next period: a frame stamped after the last one read.

        A period without a new command re-sends the last one, as the robot holds it anyway; this
        is also what moves a lock-step robot on. Before any command, any new frame will do.
        """
        if self._last_cmd is not None and not self._sent_since_advance:
            self._cmd.publish(self._last_cmd)
        self._sent_since_advance = False
        if self._last_cmd is None:
            fresh = self._muscles.wait_beyond(self._read_count, self.config.advance_timeout_s)
        else:
            seen = self._read_count
            fresh = self._muscles.wait_until(
                lambda smp: self._muscles.count > seen and self._newer(smp),
                self.config.advance_timeout_s,
            )
        if fresh:
            return OK
        self.refusals["StaleDataError"] += 1
        wait = self.config.advance_timeout_s
        return Result(Code.ERROR, f"StaleDataError: no new frame from the robot within {wait} s")

    def _newer(self, sample: RosSample) -> bool:
        try:
            # a stamp that went back is new too: read() refuses it by name
            return decode_joint_state(sample.payload).stamp_ns != self._seen_stamp_ns
        except CdrDecodeError:
            return True

    def _do_set_length_offset(self, number: int, length_mm: float) -> None:
        """Re-initialise a length origin on the gateway side: the robot keeps its own frame."""
        if self._raw_length_mm is None:
            raise mp.StaleDataError(self.config.muscle_state_topic, "no reading to offset yet")
        i = self.spec.muscle_index(number)
        self._offset_mm[i] = length_mm - self._raw_length_mm[i]


def _stamp(sample: RosSample) -> int:
    try:
        return decode_joint_state(sample.payload).stamp_ns
    except CdrDecodeError:
        return 1 << 62  # undecodable: stop waiting, read() names it
