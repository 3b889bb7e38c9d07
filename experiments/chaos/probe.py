"""The chaos experiment's eyes on the bus: motion, every frame checked, commands timed.

A bus client as the harness (``scenario``). It keeps the arm moving between random targets (a
new one every ``target_every_s`` of plant time, from the frames), and for every sensor frame:

- checks the gateway's limits on the twin's state (the sim twin runs without noise or effects,
  so a frame is its true state): every length inside the commandable range, no tension over
  the maximum (the command the twin holds, range and rate, the gateway's own monitor checks
  every step: ``hw_gateway.truth``);
- times sensor → command: the wall time from the frame's arrival here to the arrival of the
  first command answering it (both through the same router), and counts a deadline miss when
  no command answered a frame before the next frame came.

It also follows the latched model and rupture state, and answers what the kill matrix asks:
statuses, liveliness, snapshots.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bus import RequestError, ServiceBase
from experiments.harness.driver import SERVICES, ScenarioSettings
from robot.postures import sample_postures
from schemas import keys
from schemas.messages import (
    JointTarget,
    LengthCommand,
    ModelUpdate,
    RuptureState,
    SensorFrame,
    SnapshotList,
    SnapshotListRequest,
    Status,
)

# slack on the length check: a float printed and parsed back
RANGE_TOL_MM = 0.5
TENSION_TOL_N = 0.0


@dataclass
class Limits:
    """The limit checks of every frame, and the worst margins seen."""

    lo_mm: float
    hi_mm: float
    step_mm: float  # the largest length change per control period
    f_max_n: float
    checked: int = 0
    violations: list[dict[str, Any]] = field(default_factory=list)
    worst: dict[str, float] = field(
        default_factory=lambda: {"length_mm": 0.0, "step_mm": 0.0, "tension_n": 0.0}
    )

    def check(self, prev: SensorFrame | None, frame: SensorFrame) -> None:
        l = np.asarray(frame.length_mm)
        f = np.asarray(frame.tension_n)
        self.checked += 1
        self._worst("length_mm", float(np.max(np.abs(l))))
        self._worst("tension_n", float(np.max(f)))
        bad = []
        if np.any(l < self.lo_mm - RANGE_TOL_MM) or np.any(l > self.hi_mm + RANGE_TOL_MM):
            bad.append("range")
        if np.any(f > self.f_max_n + TENSION_TOL_N):
            bad.append("tension")
        if prev is not None and frame.seq > prev.seq:
            step = float(np.max(np.abs(l - np.asarray(prev.length_mm)))) / (frame.seq - prev.seq)
            # shown, not judged: the rate limit is on the command (the twin holds it, the gateway
            # checks it every step), the length follows the stiffness law
            self._worst("step_mm", step)
        if bad and len(self.violations) < 50:
            self.violations.append({"seq": frame.seq, "t_ns": frame.t_ns, "limits": bad,
                                    "length_mm": l.round(2).tolist(),
                                    "tension_n": f.round(2).tolist()})  # fmt: skip
        elif bad:
            self.violations.append({"seq": frame.seq, "limits": bad})

    def _worst(self, key: str, value: float) -> None:
        self.worst[key] = max(self.worst[key], round(value, 3))


@dataclass
class Timing:
    """Sensor → command latency and deadline misses, between ``start`` and ``stop``."""

    on: bool = False
    arrived: dict[int, float] = field(default_factory=dict)  # frame seq -> arrival [monotonic]
    answered: set[int] = field(default_factory=set)
    latencies_ms: list[float] = field(default_factory=list)
    frames: int = 0
    misses: int = 0


class ChaosProbe(ServiceBase[ScenarioSettings]):
    name = "scenario"

    def __init__(self, settings: ScenarioSettings, seed: int = 0, **kw: Any) -> None:
        super().__init__(settings, **kw)
        self.rng = np.random.default_rng(seed)
        self.lock = threading.Lock()
        self.frame: SensorFrame | None = None
        self.frames = 0
        self.limits: Limits | None = None
        self.timing = Timing()
        self.model: ModelUpdate | None = None
        self.model_seen = threading.Event()  # set on every new model version
        self.rupture: RuptureState | None = None
        self.ruptures: list[RuptureState] = []
        self.target_every_s = 2.5
        self.next_target_s = 0.0
        self.target_seq = 0
        self.moving = True
        self.trace: deque[tuple[float, float]] = deque(maxlen=200_000)  # (wall, plant t) frames

    def setup(self) -> None:
        spec = self.wait_for_spec(60.0)
        c = spec.control
        lo, hi = c.length_range_mm
        self.limits = Limits(lo, hi, c.length_rate_max_mm_per_s * c.period_s, c.tension_max_n)
        r = self.robot
        self.targets = self.publisher(keys.target(r), JointTarget)
        self.subscribe_latched(keys.model(r), ModelUpdate, self._on_model)
        self.subscribe_latched(keys.rupture(r), RuptureState, self._on_rupture)
        self.subscribe(keys.command(r), LengthCommand, self._on_command, capacity=4096)
        self.subscribe(keys.sensors(r), SensorFrame, self._on_frame, capacity=4096)

    # --- what the bus says ---------------------------------------------------------------------
    def _on_frame(self, frame: SensorFrame) -> None:
        now = time.monotonic()
        with self.lock:
            prev = self.frame
            if prev is not None and frame.seq <= prev.seq:
                prev = None  # a restarted gateway counts from 0 again: no rate across it
            assert self.limits is not None
            self.limits.check(prev, frame)
            self.frame, self.frames = frame, self.frames + 1
            self.trace.append((now, frame.t_ns * 1e-9))
            tm = self.timing
            if tm.on:
                if prev is not None and prev.seq in tm.arrived and prev.seq not in tm.answered:
                    tm.misses += 1
                tm.frames += 1
                tm.arrived[frame.seq] = now
                if len(tm.arrived) > 4096:
                    for seq in sorted(tm.arrived)[:2048]:
                        del tm.arrived[seq]
            t_s = frame.t_ns * 1e-9
            if t_s < self.next_target_s - 3 * self.target_every_s:
                self.next_target_s = t_s  # plant time went back (a new gateway)
            send = self.moving and t_s >= self.next_target_s
            if send:
                self.next_target_s = t_s + self.target_every_s
        if send:
            self._send_target(frame.t_ns)

    def _on_command(self, cmd: LengthCommand) -> None:
        now = time.monotonic()
        with self.lock:
            tm = self.timing
            if not tm.on or cmd.answers_seq in tm.answered:
                return
            t0 = tm.arrived.get(cmd.answers_seq)
            if t0 is not None:
                tm.answered.add(cmd.answers_seq)
                tm.latencies_ms.append((now - t0) * 1e3)
                if len(tm.answered) > 8192:
                    tm.answered = {s for s in tm.answered if s in tm.arrived}

    def _on_model(self, update: ModelUpdate) -> None:
        with self.lock:
            if self.model is None or update.version > self.model.version:
                self.model = update
                self.model_seen.set()

    def _on_rupture(self, state: RuptureState) -> None:
        with self.lock:
            self.rupture = state
            self.ruptures.append(state)

    def _send_target(self, t_ns: int) -> None:
        assert self.spec is not None
        theta = sample_postures(self.spec, 1, self.rng)[0]
        self.target_seq += 1
        self.targets.put(
            JointTarget(seq=self.target_seq, t_ns=t_ns, theta_ref_rad=[float(x) for x in theta])
        )

    # --- timing windows ------------------------------------------------------------------------
    def start_timing(self) -> None:
        with self.lock:
            self.timing = Timing(on=True)

    def stop_timing(self) -> Timing:
        with self.lock:
            tm, self.timing = self.timing, Timing()
        return tm

    # --- asking --------------------------------------------------------------------------------
    def status_of(self, name: str, timeout_s: float = 1.0) -> Status | None:
        try:
            st: Status = self.request(name, "status", None, Status, timeout_s=timeout_s)
            return st
        except (RequestError, Exception):
            return None

    def statuses(self, names: Any = SERVICES, timeout_s: float = 1.0) -> dict[str, Status | None]:
        """Every status at once (one thread per service: a slow one does not delay the rest)."""
        names = list(names)
        with ThreadPoolExecutor(max_workers=len(names)) as pool:
            got = list(pool.map(lambda n: self.status_of(n, timeout_s), names))
        return dict(zip(names, got, strict=True))

    def settled_statuses(
        self, timeout_s: float = 15.0, without: tuple[str, ...] = ()
    ) -> dict[str, Status | None]:
        """Statuses once every service (but those ``without``: stopped on purpose) answers and
        no reject count moved between two polls 0.3 s apart (their queues have drained); the
        last poll at the deadline."""
        end = time.monotonic() + timeout_s
        last: dict[str, Status | None] | None = None
        names = [n for n in SERVICES if n not in without]
        while True:
            now = self.statuses(names, timeout_s=2.0)
            complete = all(s is not None for s in now.values())
            if complete and last is not None and _rejects(now) == _rejects(last):
                return now
            if time.monotonic() > end:
                return now
            last = now if complete else None
            time.sleep(0.3)

    def alive(self) -> set[str]:
        try:
            replies = self._session.liveliness().get(keys.alive_all(self.robot), timeout=1.0)
            return {str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok}
        except Exception:
            return set()

    def snapshots(self) -> list[str] | None:
        try:
            got = self.request(
                "model_store", "list", SnapshotListRequest(), SnapshotList, timeout_s=2.0
            )
            return [s.snapshot_id for s in got.snapshots]
        except RequestError:
            return None

    def model_version(self) -> int | None:
        with self.lock:
            return None if self.model is None else self.model.version

    def last_frame(self) -> SensorFrame | None:
        with self.lock:
            return self.frame


def _rejects(statuses: dict[str, Status | None]) -> dict[str, dict[str, int]]:
    return {n: dict(s.rejects) for n, s in statuses.items() if s is not None}
