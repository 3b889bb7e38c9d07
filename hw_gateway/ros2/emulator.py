"""A ROS 2 robot driver on rmw_zenoh, emulated: a twin behind the topics a real driver would offer.

    python -m hw_gateway.ros2.emulator --robot elbow1 [--twin sim|mirror] [--effect NAME:k=v,...]
        [--rupture NUMBER:KIND@T_S[:OFFSET_MM]] [--fault KIND@T_S] [--lockstep]

It is node ``muscle_driver`` in namespace ``/<robot>``: it publishes the muscles and the joint
angles as sensor_msgs/JointState (SI units) and subscribes to length targets, on rmw_zenoh's keys,
with its attachments and liveliness tokens. The twin (a gateway backend: the MuJoCo sim by default)
runs the low-level stiffness control; ruptures are injected inside it at a twin time, and the
gateway can only see them in the data. Faults make the robot send bad data on purpose (``nan``,
``unknown_name``, ``wrong_length``, ``backwards``, ``garbage``, ``silence``).

Real time (default): one frame per control period. ``--lockstep``: a new period only when a length
target arrives; meanwhile the current frame is re-sent every ``heartbeat_s`` so it never goes stale.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from typing import Any, Literal

import numpy as np
import zenoh
from pydantic import BaseModel, ConfigDict, Field

from hw_gateway.backends import make_backend_config
from hw_gateway.contract import Plant, Reading
from hw_gateway.ros2 import mapping as mp
from hw_gateway.ros2.cdr import (
    FLOAT64_MULTI_ARRAY,
    JOINT_STATE,
    CdrDecodeError,
    JointStateData,
    decode_float64_array,
    decode_joint_state,
    encode_joint_state,
)
from hw_gateway.ros2.node import RosNode, RosSample
from schemas.messages import RuptureKind
from schemas.robot import RobotSpec

log = logging.getLogger("hw_gateway.ros2.emulator")
FaultKind = Literal["nan", "unknown_name", "wrong_length", "backwards", "garbage", "silence"]


class RuptureAt(BaseModel):
    number: int = Field(ge=1)
    kind: RuptureKind = "a"
    at_s: float = Field(ge=0.0, description="twin time of the rupture [s]")
    offset_mm: float = 0.0


class FaultAt(BaseModel):
    kind: FaultKind
    at_s: float = Field(0.0, ge=0.0, description="twin time from which the fault lasts [s]")


class EmulatorSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    robot: str = "elbow1"
    twin: Literal["sim", "mirror"] = "sim"
    twin_fields: dict[str, Any] = Field(default_factory=dict, description="the twin's config")
    ruptures: list[RuptureAt] = Field(default_factory=list)
    faults: list[FaultAt] = Field(default_factory=list)
    muscle_names: list[str] | None = Field(
        None, description="names the robot reports, if not its own"
    )
    lockstep: bool = False
    heartbeat_s: float = Field(0.05, gt=0.0)
    domain_id: int = 0
    namespace: str | None = None
    node_name: str = "muscle_driver"
    muscle_state_topic: str = "muscle_states"
    joint_state_topic: str | None = "joint_states"
    command_topic: str = "muscle_length_targets"
    command_type: Literal["std_msgs/msg/Float64MultiArray", "sensor_msgs/msg/JointState"] = (
        FLOAT64_MULTI_ARRAY
    )
    zenoh_mode: Literal["client", "peer"] = "client"
    zenoh_connect: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    zenoh_listen: list[str] = Field(default_factory=list)
    duration_s: float | None = Field(None, gt=0.0, description="stop after this twin time")


class RobotEmulator:
    """The driver node on an open session; ``start`` runs its loop in a thread, ``stop`` ends it."""

    def __init__(self, settings: EmulatorSettings, spec: RobotSpec, session: zenoh.Session) -> None:
        self.s, self.spec = settings, spec
        self.twin: Plant = make_backend_config(settings.twin, **settings.twin_fields).build(spec)
        for step in (self.twin.configure, self.twin.activate):
            res = step()
            if not res.ok:
                raise RuntimeError(f"twin {step.__name__} failed: {res.reason}")
        self.names = tuple(settings.muscle_names or spec.muscle_names)
        self.ignored: Counter[str] = Counter()
        self.frames = 0
        self._pending = sorted(settings.ruptures, key=lambda r: r.at_s)
        self._cmd: np.ndarray | None = None
        self._cmd_event = threading.Event()
        self._stop = threading.Event()
        self._t0_ns = time.time_ns()
        ns = settings.namespace or f"/{spec.name}"
        self.node = RosNode(session, settings.node_name, ns, settings.domain_id)
        self._pub_m = self.node.publisher(settings.muscle_state_topic, JOINT_STATE)
        self._pub_j = None
        if settings.joint_state_topic is not None:
            self._pub_j = self.node.publisher(settings.joint_state_topic, JOINT_STATE)
        self.node.subscription(settings.command_topic, settings.command_type, self._on_command)
        self._thread = threading.Thread(target=self._loop, name="ros2-emulator", daemon=True)

    # --- robot side of the command topic ------------------------------------------------------
    def _on_command(self, sample: RosSample) -> None:
        topic = self.s.command_topic
        try:
            if self.s.command_type == FLOAT64_MULTI_ARRAY:
                data_m, _ = decode_float64_array(sample.payload)
            else:
                msg = decode_joint_state(sample.payload)
                if tuple(msg.name) != tuple(self.spec.muscle_names):
                    raise mp.UnknownNamesError(topic, f"targets for {list(msg.name)}")
                data_m = msg.position
            l_ref_mm = mp.length_targets_from_ros(topic, data_m, self.spec)
        except (CdrDecodeError, mp.RobotInputError) as exc:
            self.ignored[type(exc).__name__] += 1  # a driver ignores a bad target and holds
            log.warning("ignored length target: %s", exc)
            return
        self._cmd = l_ref_mm
        self._cmd_event.set()

    # --- loop ---------------------------------------------------------------------------------
    def start(self) -> RobotEmulator:
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the loop, withdraw the node from the graph, shut the twin down (idempotent)."""
        if self._stop.is_set() and not self._thread.is_alive() and self.node.closed:
            return
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.node.close()
        if self.twin.state.value != "finalized":
            self.twin.shutdown()

    def inject_rupture(self, number: int, kind: RuptureKind = "a", offset_mm: float = 0.0) -> None:
        """Rupture muscle ``number`` at the twin's next period, on the loop thread like the
        scheduled ruptures (an experimenter's hand on the robot; the gateway is not told)."""
        self._pending.insert(0, RuptureAt(number=number, kind=kind, at_s=0.0, offset_mm=offset_mm))

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _loop(self) -> None:
        period = self.spec.control.period_s
        next_tick = time.monotonic()
        reading = self._publish()
        while not self._stop.is_set():
            if self.s.duration_s is not None and reading.t_ns * 1e-9 >= self.s.duration_s:
                return
            if self.s.lockstep:
                if not self._cmd_event.wait(self.s.heartbeat_s):
                    self._send(reading)  # same frame again: alive, but no new period
                    continue
            else:
                next_tick += period
                self._stop.wait(max(0.0, next_tick - time.monotonic()))
            self._cmd_event.clear()
            reading = self._step()

    def _step(self) -> Reading:
        t_s = self._read().t_ns * 1e-9
        while self._pending and self._pending[0].at_s <= t_s:
            r = self._pending.pop(0)
            res = self.twin.inject_rupture(r.number, r.kind, r.offset_mm)  # type: ignore[attr-defined]
            log.info("rupture #%d (%s) at %.3f s: %s", r.number, r.kind, t_s, res.code.value)
        if self._cmd is not None:
            self.twin.write(self._cmd)
        self.twin.advance()
        return self._publish()

    def _read(self) -> Reading:
        rr = self.twin.read()
        if rr.reading is None:
            raise RuntimeError(f"twin read failed: {rr.result.reason}")
        return rr.reading

    def _publish(self) -> Reading:
        reading = self._read()
        self._send(reading)
        self.frames += 1
        return reading

    def _send(self, reading: Reading) -> None:
        faults = {f.kind for f in self.s.faults if reading.t_ns * 1e-9 >= f.at_s}
        if "silence" in faults:
            return
        stamp = self._t0_ns + reading.t_ns - (1_000_000_000 if "backwards" in faults else 0)
        pos_m, eff_n = mp.muscle_state_to_ros(reading.length_mm, reading.tension_n)
        names = list(self.names)
        if "nan" in faults:
            eff_n = eff_n.copy()
            eff_n[0] = np.nan
        if "unknown_name" in faults:
            names[0] = "ghost_muscle"
        if "wrong_length" in faults:
            pos_m = pos_m[:-1]
        msg = JointStateData(stamp, tuple(names), pos_m, np.zeros(0), eff_n)
        payload = encode_joint_state(msg)
        if "garbage" in faults:
            payload = payload[:4] + b"\xff" * 6
        self._pub_m.publish(payload)
        if self._pub_j is not None and reading.theta_rad is not None:
            joints = JointStateData(stamp, tuple(self.spec.joint_names), reading.theta_rad,
                                    np.zeros(0), np.zeros(0))  # fmt: skip
            self._pub_j.publish(encode_joint_state(joints))


# --- the process -------------------------------------------------------------------------------


def main(settings: EmulatorSettings) -> int:
    """Run the emulator until SIGTERM/SIGINT (or ``duration_s``); 0 on a clean stop."""
    import signal

    from hw_gateway.ros2.node import zenoh_config
    from schemas.robots import load_robot

    spec = load_robot(settings.robot)
    conf = zenoh_config(settings.zenoh_mode, settings.zenoh_connect, settings.zenoh_listen)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    with zenoh.open(conf) as session:
        emu = RobotEmulator(settings, spec, session).start()
        log.info(
            "emulating %s as %s on %s", spec.name, emu.node.entity.token(), settings.zenoh_connect
        )
        while not stop.is_set() and emu.running:
            stop.wait(0.1)
        emu.stop()
        log.info("stopped after %d frames; ignored targets: %s", emu.frames, dict(emu.ignored))
    return 0


def _parse_effect(text: str) -> dict[str, Any]:
    name, _, rest = text.partition(":")
    params = {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        params[key] = float(value)
    return {"name": name, "params": params}


def _parse_rupture(text: str) -> RuptureAt:
    """``2:a@1.5`` or ``2:b@1.5:20`` (muscle #2, kind b at 1.5 s, 20 mm offset)."""
    head, _, tail = text.partition("@")
    number, _, kind = head.partition(":")
    at_s, _, offset = tail.partition(":")
    return RuptureAt(number=int(number), kind=kind or "a", at_s=float(at_s),
                     offset_mm=float(offset or 0.0))  # fmt: skip


def _parse_fault(text: str) -> FaultAt:
    kind, _, at_s = text.partition("@")
    return FaultAt.model_validate({"kind": kind, "at_s": float(at_s or 0.0)})


def parse_args(argv: list[str] | None = None) -> EmulatorSettings:
    import argparse

    p = argparse.ArgumentParser(prog="python -m hw_gateway.ros2.emulator", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--robot", default="elbow1")
    p.add_argument("--twin", choices=["sim", "mirror"], default="sim")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--effect", action="append", default=[], help="NAME:key=value,... (sim twin)")
    p.add_argument("--rupture", action="append", default=[], help="NUMBER:KIND@T_S[:OFFSET_MM]")
    p.add_argument("--fault", action="append", default=[], help="KIND@T_S: send bad data")
    p.add_argument("--lockstep", action="store_true")
    p.add_argument("--domain-id", type=int, default=0)
    p.add_argument("--namespace", default=None)
    p.add_argument("--muscle-names", default=None, help="comma separated names to report")
    p.add_argument("--command-type", default=FLOAT64_MULTI_ARRAY,
                   choices=[FLOAT64_MULTI_ARRAY, JOINT_STATE])  # fmt: skip
    p.add_argument("--connect", action="append", default=None, help="zenoh endpoint")
    p.add_argument("--listen", action="append", default=[], help="zenoh listen endpoint")
    p.add_argument("--mode", choices=["client", "peer"], default="client")
    p.add_argument("--duration", type=float, default=None, help="stop after this twin time [s]")
    a = p.parse_args(argv)
    twin_fields: dict[str, Any] = {}
    if a.twin == "sim":
        twin_fields = {"seed": a.seed, "effects": [_parse_effect(e) for e in a.effect]}
    return EmulatorSettings(
        robot=a.robot, twin=a.twin, twin_fields=twin_fields,
        ruptures=[_parse_rupture(r) for r in a.rupture], faults=[_parse_fault(f) for f in a.fault],
        muscle_names=a.muscle_names.split(",") if a.muscle_names else None, lockstep=a.lockstep,
        domain_id=a.domain_id, namespace=a.namespace, command_type=a.command_type,
        zenoh_mode=a.mode, zenoh_connect=a.connect or ["tcp/127.0.0.1:7447"],
        zenoh_listen=a.listen, duration_s=a.duration,
    )  # fmt: skip


def emulator_argv(
    robot: str,
    connect: list[str],
    *,
    twin: str = "sim",
    lockstep: bool = False,
    ruptures: list[str] | None = None,
    effects: list[str] | None = None,
    faults: list[str] | None = None,
) -> list[str]:
    """The command line that starts the emulator as a process (for launchers and demos)."""
    import sys

    argv = [sys.executable, "-m", "hw_gateway.ros2.emulator", "--robot", robot, "--twin", twin]
    argv += ["--lockstep"] if lockstep else []
    for flag, items in (("--connect", connect), ("--rupture", ruptures), ("--effect", effects),
                        ("--fault", faults)):  # fmt: skip
        for item in items or []:
            argv += [flag, item]
    return argv


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    raise SystemExit(main(parse_args()))
