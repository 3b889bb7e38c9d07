"""The bus figures: the whole system through the launcher, measured from a bus client.

- ``bus_sensor_to_command_ms``: every service up, the sim gateway in real time at 100 Hz; for
  each sensor frame, the time from its arrival at this client to the arrival of the controller's
  command that answers it (``answers_seq``). Both arrive through the same router, so the figure is
  the controller's receive → solve → publish path plus one router hop.
- ``lockstep_rtf``: the same services with the gateway in lock-step; plant seconds per wall second
  in one-plant-second windows (median, and the slowest 1 % as p99).
- ``memory``: RSS of every launched process (router included) at the end of the real-time run.

The model store is seeded with a model trained briefly from the geometric model (the documented
start of a learner without a model); targets are random postures held for 2 s of plant time.
"""

from __future__ import annotations

import contextlib
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import psutil
import zenoh

from bench.core import make_setup
from robot.postures import sample_postures
from schemas import codec, keys
from schemas.messages import JointTarget, LengthCommand, SensorFrame
from schemas.robot import RobotSpec

ROBOT = "elbow1"
HOLD_S = 2.0
WARMUP_S = 2.0


class Probe:
    """Subscribes to sensors and commands, answers frames with targets, keeps the timings."""

    def __init__(self, session: zenoh.Session, spec: RobotSpec, seed: int = 0) -> None:
        self.spec = spec
        self.lock = threading.Lock()
        self.arrived_ns: dict[int, int] = {}
        self.latency_ms: list[float] = []
        # the controller solves once per target, then interpolates: the first command after a
        # new target carries the solve, so its latency is kept apart as well
        self.solve_latency_ms: list[float] = []
        self._solve_after: int | None = None
        self.frames: list[tuple[int, int]] = []  # (wall ns, plant ns)
        # lock-step legs: a command's arrival to the next frame's (the gateway's turn)
        self.gateway_turn_ms: list[float] = []
        self._last_cmd_ns: int | None = None
        self.measuring = False
        self.next_target_ns = 0
        self.target_seq = 0
        self._spec, self._rng = spec, np.random.default_rng(seed)
        enc = codec.encoding_for(JointTarget)
        self._target = session.declare_publisher(
            keys.target(spec.name), encoding=zenoh.Encoding(enc)
        )
        self._subs = [
            session.declare_subscriber(keys.sensors(spec.name), self._on_sensor),
            session.declare_subscriber(keys.command(spec.name), self._on_command),
        ]

    def _on_sensor(self, sample: zenoh.Sample) -> None:
        now = time.perf_counter_ns()
        frame = codec.decode(
            sample.payload.to_bytes(), SensorFrame, key=str(sample.key_expr), spec=self.spec
        )
        with self.lock:
            self.arrived_ns[frame.seq] = now
            if len(self.arrived_ns) > 4096:
                self.arrived_ns.pop(next(iter(self.arrived_ns)))
            if self.measuring:
                self.frames.append((now, frame.t_ns))
                if self._last_cmd_ns is not None:
                    self.gateway_turn_ms.append((now - self._last_cmd_ns) * 1e-6)
            self._last_cmd_ns = None
        if frame.t_ns >= self.next_target_ns:
            self.next_target_ns = frame.t_ns + int(HOLD_S * 1e9)
            self._send_target(frame.t_ns)
            self._solve_after = frame.seq

    def _send_target(self, t_ns: int) -> None:
        theta = sample_postures(self._spec, 1, self._rng)[0]
        self.target_seq += 1
        msg = JointTarget(seq=self.target_seq, t_ns=t_ns, theta_ref_rad=theta.tolist())
        self._target.put(codec.encode(msg))

    def _on_command(self, sample: zenoh.Sample) -> None:
        now = time.perf_counter_ns()
        cmd = codec.decode(
            sample.payload.to_bytes(), LengthCommand, key=str(sample.key_expr), spec=self.spec
        )
        if cmd.source != "controller":
            return
        with self.lock:
            t0 = self.arrived_ns.get(cmd.answers_seq)
            if not self.measuring or t0 is None:
                return
            self._last_cmd_ns = now
            self.latency_ms.append((now - t0) * 1e-6)
            if self._solve_after is not None and cmd.answers_seq > self._solve_after:
                self.solve_latency_ms.append((now - t0) * 1e-6)
                self._solve_after = None

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()  # type: ignore[no-untyped-call]
        self._target.undeclare()  # type: ignore[no-untyped-call]


def _windows_rtf(frames: list[tuple[int, int]], window_s: float = 1.0) -> list[float]:
    """Plant seconds per wall second over consecutive windows of ``window_s`` plant seconds."""
    out, start = [], 0
    for k in range(1, len(frames)):
        if (frames[k][1] - frames[start][1]) * 1e-9 >= window_s:
            wall = (frames[k][0] - frames[start][0]) * 1e-9
            out.append((frames[k][1] - frames[start][1]) * 1e-9 / wall)
            start = k
    return out


def _load() -> list[float] | None:
    from bench.timing import load_average

    return load_average()


def _null(reason: str) -> dict[str, Any]:
    return {"median": None, "p99": None, "reason": reason}


def _rss_mib(up: Any) -> dict[str, float]:
    out = {}
    for name, alive in up.running().items():
        if alive:
            with contextlib.suppress(psutil.Error):
                out[name] = psutil.Process(up.pid(name)).memory_info().rss / 2**20
    return out


def _cpu_s(up: Any) -> dict[str, float]:
    """CPU seconds (user + system) each launched process has used so far."""
    out = {}
    for name, alive in up.running().items():
        if alive:
            with contextlib.suppress(psutil.Error):
                t = psutil.Process(up.pid(name)).cpu_times()
                out[name] = t.user + t.system
    return out


def _frames_in_window(probe: Probe) -> int:
    with probe.lock:
        return len(probe.frames)


def _run(up: Any, spec: RobotSpec, seconds: float) -> tuple[Probe, dict[str, Any]]:
    from bench import frame_profile
    from experiments.harness.driver import SERVICES

    missing = up.wait_alive(list(SERVICES), robot=spec.name, timeout_s=120.0)
    if missing:
        raise RuntimeError(f"services not alive after 120 s: {sorted(missing)}")
    with up.session() as session:
        probe = Probe(session, spec)
        try:
            time.sleep(WARMUP_S)
            names = list(up.running())
            prof0 = frame_profile.fetch(session, spec.name, names)
            cpu0, t0 = _cpu_s(up), time.monotonic()
            probe.measuring = True
            end = t0 + seconds
            while time.monotonic() < end:
                up.check()
                time.sleep(0.1)
            probe.measuring = False
            wall = time.monotonic() - t0
            cpu_s = {k: v - cpu0.get(k, 0.0) for k, v in _cpu_s(up).items()}
            prof1 = frame_profile.fetch(session, spec.name, names)
            frames = _frames_in_window(probe)
            info = {
                "rss_mib": _rss_mib(up),
                "cpu_cores_used": {k: v / wall for k, v in cpu_s.items()},
                "machine_load": _load(),
                "frames": frames,
                "cpu_per_frame_ms": frame_profile.cpu_per_frame(prof0, prof1, cpu_s, frames),
                "timeline": frame_profile.timeline(prof1),
            }
        finally:
            probe.close()
    return probe, info


TRACE_FRAMES = 4000  # stamps each service keeps for the frame profile (bus.profile)


def _launcher(
    robot: str, state: Path, lockstep: bool, log: Any, env: dict[str, str] | None = None
) -> Any:
    from launcher.core import Launcher

    return Launcher(
        profile="sim",
        lockstep=lockstep,
        robot=robot,
        state_dir=state,
        log=log,
        color=False,
        env={"RMAE_TRACE_FRAMES": str(TRACE_FRAMES), **(env or {})},
    )


def _seed_store(up: Any, model: Any, robot: str) -> None:
    """The model where the launcher's model-store volume keeps the latest one."""
    from bus.model_codec import encode_model
    from services.model_store.store import ModelStore

    model.version = 1
    ModelStore(up.volume_dir("model-store-data") / "models", robot).save_latest(
        encode_model(model, 0, "initial")
    )


def _one(
    robot: str,
    setup: Any,
    lockstep: bool,
    seconds: float,
    tmp: Path,
    env: dict[str, str] | None = None,
) -> tuple[Probe, dict[str, Any]]:
    """One system run; raises with the log's tail when it cannot be had."""
    state = tmp / f"{robot}-{'lockstep' if lockstep else 'realtime'}"
    log_path = tmp / f"{state.name}.log"
    try:
        with log_path.open("w") as log:
            up = _launcher(robot, state, lockstep, log, env)
            _seed_store(up, setup.model.copy(), robot)  # before the learner starts
            with up:
                return _run(up, setup.spec, seconds)
    except Exception as exc:
        tail = log_path.read_text().splitlines()[-5:] if log_path.exists() else []
        raise RuntimeError(f"{type(exc).__name__}: {exc}; log tail: {tail}") from exc


def measure_bus(
    seconds: float, train_epochs: int = 5, robots: tuple[str, ...] = (ROBOT,)
) -> dict[str, Any]:
    """The bus figures of each robot and the RSS per service; null figures with a reason on
    failure. The top-level ``bus_sensor_to_command_ms`` and ``lockstep_rtf`` are elbow1's (the
    first robot's), as bench.json has always kept them."""
    result: dict[str, Any] = {"memory": {}, "raw": {}, "by_robot": {}}
    with tempfile.TemporaryDirectory(prefix="rmae-bench-", ignore_cleanup_errors=True) as tmp:
        for robot in robots:
            setup = make_setup(robot, train_epochs=train_epochs)
            result["by_robot"][robot] = _robot_bus(robot, setup, seconds, Path(tmp))
    first = result["by_robot"][robots[0]]
    for key in ("bus_sensor_to_command_ms", "lockstep_rtf"):
        result[key] = first[key]
    result["memory"] = first["memory"]
    result["raw"] = first["raw"]
    return result


def _robot_bus(robot: str, setup: Any, seconds: float, tmp: Path) -> dict[str, Any]:
    out: dict[str, Any] = {"memory": {}, "raw": {}, "profile": {}}
    for lockstep in (False, True):
        key = "lockstep_rtf" if lockstep else "bus_sensor_to_command_ms"
        mode = "lockstep" if lockstep else "realtime"
        try:
            probe, info = _one(robot, setup, lockstep, seconds, tmp)
        except RuntimeError as exc:  # a figure that cannot be had is reported, not raised
            out[key] = _null(str(exc))
            if not lockstep:
                out["memory"] = {"services_rss_mib": None, "reason": out[key]["reason"]}
            continue
        out["profile"][mode] = {
            "cpu_per_frame_ms": info.pop("cpu_per_frame_ms"),
            "timeline": info.pop("timeline"),
            "frames": info["frames"],
        }
        if lockstep:
            rtf = _windows_rtf(probe.frames)
            out[key] = _summary(rtf, slow_tail_low=True, what="lock-step windows")
            out["raw"][key] = rtf
            out["raw"]["lockstep_controller_leg_ms"] = probe.latency_ms
            out["raw"]["lockstep_gateway_leg_ms"] = probe.gateway_turn_ms
            out["raw"]["lockstep_processes"] = info
        else:
            out[key] = _summary(probe.latency_ms, slow_tail_low=False, what="commands")
            out["raw"][key] = probe.latency_ms
            out["raw"]["first_command_after_target_ms"] = probe.solve_latency_ms
            out["raw"]["frames_measured"] = len(probe.frames)
            out["memory"] = {"services_rss_mib": info["rss_mib"]}
            out["raw"]["realtime_processes"] = info
    return out


def _summary(values: list[float], slow_tail_low: bool, what: str) -> dict[str, Any]:
    if not values:
        return _null(f"no {what} were observed")
    q = 1 if slow_tail_low else 99
    return {
        "median": float(np.median(values)),
        "p99": float(np.percentile(values, q)),
        "n": len(values),
    }
