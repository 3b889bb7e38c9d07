"""The detection matrix's driver: random motion, a cut at a chosen moment, the verdict, a repair.

A bus client like the demo's (``scenario``). It keeps the arm moving between random targets and
runs its cells in turn, each a small state machine advanced by the sensor frames:

1. wait for the cell's moment (``when``): ``ready_1s`` 1 s after the system was ready (after a
   repair: 1 s after the guard's 2 s of settling), ``warmup`` once the detector's anomaly model
   has half its samples, ``built`` as soon as it is ready, ``update`` on the learner's next
   model update, ``relearning`` 5 s into the relearning that follows the previous cell's repair,
   ``detector_restart``/``learner_restart`` 2 s after that service was SIGKILLed and started
   again (the run loop, which holds the launcher, does the kill and the restart); named alone,
   ``settling`` 0.5 s after the previous cell's repair, inside the guard's settling;
2. cut the muscle through the sim gateway, and watch the anomaly reports and rupture states;
3. on the verdict (or after ``verdict_timeout_s`` of plant time), ask every service for its
   rupture-state version and the learner for what it stored;
4. repair: the muscle back on the twin, the model-store's snapshot restored, the muscle intact.

Before the cells an intact period of ``intact_s`` plant time counts the false alarms.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import numpy as np

from bus import RequestError, ServiceBase
from experiments.detection.cells import RESTARTED, SETTLING_CUT_S, Cell
from experiments.harness.driver import SERVICES, ScenarioSettings
from robot.guard import LOW_FRAC
from robot.postures import sample_postures
from schemas import keys
from schemas.messages import (
    AnomalyReport,
    JointTarget,
    MaintenanceRequest,
    ModelUpdate,
    Reply,
    ReplyCode,
    RestoreRequest,
    RuptureState,
    SensorFrame,
    SimRepairRequest,
    SimRuptureRequest,
    Status,
)

log = logging.getLogger("experiments.detection")
SLACK_WATCH_S = 5.0  # plant time after a repair or a (b) verdict in which slack is looked for
BEND_TOL_RAD = 0.15  # a bent joint is there within this of its angle
# a bent target's commanded angle is trimmed by this share of the joint's error at the end of the
# last bent target, up to BEND_TRIM_MAX_RAD: the arm's controller can miss a posture by more than
# BEND_TOL_RAD for minutes (arm5 after some repairs), and a warm-up cut then never came
BEND_GAIN = 0.5
BEND_TRIM_MAX_RAD = 0.5


class DetectionDriver(ServiceBase[ScenarioSettings]):
    name = "scenario"

    def __init__(
        self,
        settings: ScenarioSettings,
        cells: list[Cell],
        intact_s: float,
        seed: int = 0,
        verdict_timeout_s: float = 30.0,
        **kw: Any,
    ) -> None:
        super().__init__(settings, **kw)
        self.cells, self.intact_s, self.verdict_timeout_s = cells, intact_s, verdict_timeout_s
        self.wait_limit_s = 600.0  # plant time a cell waits for its moment before it is skipped
        self.rng = np.random.default_rng(seed)
        self.lock = threading.Lock()
        self.done = threading.Event()
        self.k = -1  # the cell running; -1: the intact period
        self.phase = "intact"
        self.t0_ns: int | None = None
        self.t_s = 0.0
        self.phase_since_s = 0.0
        self.next_target_s = 0.0
        self.target_seq = 0
        self.busy = False  # a request thread is out (inject, survey, repair)
        self.detector: dict[str, Any] = {}
        self.model_updates = 0
        self.update_mark = 0
        self.restart_wanted: str | None = None  # a service for the run loop to kill and restart
        self.restarted = threading.Event()
        self.busy_retries = 0  # repair steps asked again while a verification ran
        self.state: RuptureState | None = None
        self.alarms: list[dict[str, Any]] = []  # every new alarm of the whole run
        self.intact_verdicts: dict[str, int] = {}
        self._alarmed: set[int] = set()
        # per cell: (t [s], d of the cut muscle) and (t [s], its tension [N]) after the cut
        self.d_trace: dict[int, list[tuple[float, float]]] = {}
        self.f_trace: dict[int, list[tuple[float, float]]] = {}
        self.last_frame: SensorFrame | None = None
        # after each repair and (b) verdict: how long each intact muscle stayed under the guard's
        # floor (the slack its settling waits out)
        self.settle_events: list[dict[str, Any]] = []
        self._settling: dict[str, Any] | None = None
        self._low_from_mm: dict[int, float] = {}  # a low muscle's length when it went low
        self.f_low_n = 0.0
        self.bend_trim: dict[int, float] = {}  # joint index -> trim of its bent target [rad]
        self._bend_sent = False  # the last target bent the joints

    # --- wiring --------------------------------------------------------------------------------
    def setup(self) -> None:
        self.wait_for_spec()
        assert self.spec is not None
        self.f_low_n = LOW_FRAC * self.spec.control.f_bias_n
        r = self.robot
        self.targets = self.publisher(keys.target(r), JointTarget)
        self.subscribe_latched(keys.rupture(r), RuptureState, self.on_rupture)
        self.subscribe(keys.anomaly(r), AnomalyReport, self.on_anomaly, capacity=2048)
        self.subscribe(keys.model(r), ModelUpdate, self.on_model, capacity=64)

    def start(self) -> None:
        threading.Thread(target=self._poll_detector, daemon=True).start()
        self.subscribe(keys.sensors(self.robot), SensorFrame, self.on_frame, capacity=2048)

    # --- inputs --------------------------------------------------------------------------------
    def on_model(self, _update: Any) -> None:
        with self.lock:
            self.model_updates += 1

    def on_rupture(self, state: RuptureState) -> None:
        with self.lock:
            if self.state is not None and state.version <= self.state.version:
                return
            if self.phase == "intact" and self.state is not None:
                # a verdict while nothing is broken: (c) a cleared alarm, (a)/(b) a false one
                for old, new in zip(self.state.states, state.states, strict=True):
                    if new != old and new in ("a", "b", "c"):
                        self.intact_verdicts[new] = self.intact_verdicts.get(new, 0) + 1
            old_states = self.state.states if self.state is not None else state.states
            if any(n == "b" and o != "b" for o, n in zip(old_states, state.states, strict=True)):
                self._watch_slack("b_verdict")
            self.state = state

    def on_anomaly(self, rep: AnomalyReport) -> None:
        with self.lock:
            if self.t0_ns is None:
                return
            t = (rep.t_ns - self.t0_ns) * 1e-9
            for n in rep.flagged:
                if n not in self._alarmed:
                    self.alarms.append(
                        {"t_s": round(t, 3), "muscle": n, "by": rep.raised_by(n), "cell": self.k}
                    )
            self._alarmed = set(rep.flagged)
            cell = self._cell()
            if cell is not None and cell.injected_t_s is not None and self.phase == "cut":
                self.d_trace.setdefault(self.k, []).append((t, rep.d[cell.muscle - 1]))
                if cell.detected_t_s is None and cell.muscle in rep.flagged:
                    cell.detected_t_s = round(t, 3)
                    cell.raised_by = rep.raised_by(cell.muscle)

    def on_frame(self, frame: SensorFrame) -> None:
        with self.lock:
            if self.done.is_set():
                return
            if self.t0_ns is None:
                self.t0_ns = frame.t_ns
            self.t_s = (frame.t_ns - self.t0_ns) * 1e-9
            self.last_frame = frame
            if self._settling is not None:
                self._note_slack(frame)
            cell = self._cell()
            if cell is not None and cell.injected_t_s is not None and self.phase == "cut":
                # the cut muscle's tension, the guard's signal, beside its d_j for the report
                self.f_trace.setdefault(self.k, []).append(
                    (self.t_s, frame.tension_n[cell.muscle - 1])
                )
            if self.t_s >= self.next_target_s:
                self._send_target(frame.t_ns)
            if not self.busy:
                self._advance()

    # --- the cells -------------------------------------------------------------------------------
    def _cell(self) -> Cell | None:
        return self.cells[self.k] if 0 <= self.k < len(self.cells) else None

    def _enter(self, phase: str) -> None:
        self.phase, self.phase_since_s = phase, self.t_s
        cell = self._cell()
        if phase == "wait" and cell is not None and cell.bend:
            self.next_target_s = self.t_s  # the next target bends the joints at once

    def _advance(self) -> None:
        if self.phase == "intact":
            if self.t_s >= self.intact_s:
                self.k += 1
                self._enter("wait")
            return
        cell = self._cell()
        if cell is None:
            self.done.set()
            return
        if self.phase == "wait" and self.t_s - self.phase_since_s > self.wait_limit_s:
            cell.error = f"its moment ({cell.when}) did not come in {self.wait_limit_s:.0f} s"
            self.k += 1
            self._enter("wait")
        elif self.phase == "wait" and cell.when in RESTARTED and self.t_s - self.phase_since_s >= 1:
            self.restarted.clear()
            self.restart_wanted = RESTARTED[cell.when]
            self._enter("restarting")
        elif self.phase == "restarting" and self.restarted.is_set():
            self._enter("restarted")
        elif self._cut_now(cell):
            cell.injected_t_s = round(self.t_s, 3)
            cell.detector_ready_at_cut = bool(self.detector.get("ready"))
            if cell.bend and self.spec is not None:
                names = self.spec.joint_names
                cell.bend_trim_rad = {
                    j: round(self.bend_trim.get(names.index(j), 0.0), 3) for j in cell.bend
                }
            self._enter("cut")
            self._spawn(self._inject, cell)
        elif self.phase == "cut":
            st = self.state
            before = -1 if cell.rupture_version is None else cell.rupture_version
            seen = st is not None and st.version > before
            if seen and st is not None and st.states[cell.muscle - 1] in ("a", "b"):
                self._enter("verdict")
                self._spawn(self._survey, cell, st)
            elif self.t_s - self.phase_since_s > self.verdict_timeout_s:
                cell.error = cell.error or "no verdict in time"
                self._enter("verdict")
                self._spawn(self._survey, cell, st)
        elif self.phase == "repaired":
            self.k += 1
            self.update_mark = self.model_updates
            self._enter("wait")

    def _cut_now(self, cell: Cell) -> bool:
        if not self._bent(cell):
            return False
        if cell.when in RESTARTED:  # 2 s after the restarted service is back
            return self.phase == "restarted" and self.t_s - self.phase_since_s >= 2.0
        return self.phase == "wait" and self._due(cell)

    def _bent(self, cell: Cell) -> bool:
        """The cell's bent joints are there (within 0.15 rad); True for a cell with none."""
        frame = self.last_frame
        if not cell.bend:
            return True
        if self.spec is None or frame is None or frame.theta_rad is None:
            return False
        names = self.spec.joint_names
        off = max(abs(frame.theta_rad[names.index(j)] - a) for j, a in cell.bend.items())
        waiting = self.phase in ("wait", "restarting", "restarted")
        if waiting and (cell.bend_closest_rad is None or off < cell.bend_closest_rad):
            cell.bend_closest_rad = round(off, 3)
        return off < BEND_TOL_RAD

    def _bent_target(self, d: int, angle: float) -> float:
        """Joint ``d``'s commanded angle for a target that bends it to ``angle``: the angle plus
        a trim that grows by BEND_GAIN of the error the joint ended the last bent target with."""
        assert self.spec is not None
        frame = self.last_frame
        trim = self.bend_trim.get(d, 0.0)
        if self._bend_sent and frame is not None and frame.theta_rad is not None:
            err = angle - float(frame.theta_rad[d])
            trim = float(np.clip(trim + BEND_GAIN * err, -BEND_TRIM_MAX_RAD, BEND_TRIM_MAX_RAD))
            self.bend_trim[d] = trim
        lo, hi = self.spec.joint_ranges_rad()[d]
        return float(np.clip(angle + trim, lo, hi))

    def _due(self, cell: Cell) -> bool:
        waited = self.t_s - self.phase_since_s
        n, ready = int(self.detector.get("n_samples", 0)), bool(self.detector.get("ready"))
        need = int(self.detector.get("min_samples", 50))
        if cell.when == "ready_1s":
            # after a repair, 1 s after the guard's settling (2 s, robot.guard) has ended
            return waited >= (1.0 if self.k == 0 else 3.0)
        if cell.when == "warmup":
            return not ready and n >= max(1, need // 2) and waited >= 1.0
        if cell.when == "built":
            return ready and waited >= 1.0
        if cell.when == "relearning":
            return self.k > 0 and waited >= 5.0
        if cell.when == "settling":
            return self.k > 0 and waited >= SETTLING_CUT_S
        return self.model_updates > self.update_mark and waited >= 1.0  # "update"

    def _spawn(self, fn: Any, *args: Any) -> None:
        self.busy = True

        def run() -> None:
            try:
                fn(*args)
            except Exception as exc:  # a failed step ends the run with a reason, not a hang
                log.exception("detection step failed")
                cell = self._cell()
                if cell is not None:
                    cell.error = repr(exc)
                self.done.set()
            finally:
                self.busy = False

        threading.Thread(target=run, daemon=True).start()

    def _inject(self, cell: Cell) -> None:
        cell.rupture_version = self.state.version if self.state is not None else 0
        req = SimRuptureRequest(muscle=cell.muscle, kind=cell.kind, offset_mm=cell.offset_mm)
        reply = self.request("gateway", "sim_rupture", req, Reply, timeout_s=5.0)
        if not reply.ok:
            raise RuntimeError(f"sim_rupture refused: {reply.error}")
        cut_s = reply.detail.get("t_s")
        if cut_s is not None and self.t0_ns is not None:
            # the plant ran on while the request travelled: the cut is when the gateway made it,
            # and the frames before it (and samples from them) are of the intact robot
            with self.lock:
                cell.injected_t_s = round(float(cut_s) - self.t0_ns * 1e-9, 3)

    def _survey(self, cell: Cell, state: RuptureState | None) -> None:
        cell.verdict = None if state is None else state.states[cell.muscle - 1]
        cell.rupture_version = None if state is None else state.version
        if state is not None and cell.verdict == "b":
            applied = abs(state.offsets_mm[cell.muscle - 1])
            cell.reinit_error_mm = round(abs(applied - cell.offset_mm), 2)
        self.stop_event.wait(1.0)  # the new state reaches every service
        for name in SERVICES:
            st = self._status(name)
            cell.versions[name] = None if st is None else st.rupture_version
            if name == "learner" and st is not None and cell.injected_t_s is not None:
                cut_ns = (self.t0_ns or 0) + int(cell.injected_t_s * 1e9)
                stored = st.detail.get("stored_recent", [])
                late = [
                    t_ns
                    for t_ns, version in stored
                    if t_ns >= cut_ns and (version is None or version < (cell.rupture_version or 0))
                ]
                cell.learned_without_r = len(late)
                # how long after the cut each such sample's frame was
                cell.learned_without_r_after_s = [round((t - cut_ns) * 1e-9, 3) for t in late]
        self._repair(cell)

    def _repair(self, cell: Cell) -> None:
        why = f"detection matrix: repairing #{cell.muscle}"
        self._ask("verifier", "maintenance", MaintenanceRequest(hold=True, reason=why))
        self._ask("gateway", "sim_repair", SimRepairRequest(muscle=cell.muscle))
        self._ask("model_store", "restore", RestoreRequest(repaired_muscles=[cell.muscle]), 15.0)
        with self.lock:
            self._watch_slack("repair")
            self._enter("repaired")

    def _watch_slack(self, after: str) -> None:
        cell = self._cell()
        self._settling = {
            "after": after,
            "cell": self.k,
            "muscle": None if cell is None else cell.muscle,
            "t_s": round(self.t_s, 3),
            "low_until_s": {},  # muscle number → the last time after it under the floor [s]
            # muscle number → the most it wound in while under the floor [mm] (a slack wire
            # taken up; a wire off its end winds its whole slack, 57 mm in the paper's (b))
            "wound_mm": {},
        }
        self._low_from_mm = {}
        self.settle_events.append(self._settling)

    def _note_slack(self, frame: SensorFrame) -> None:
        ev = self._settling
        assert ev is not None and self.spec is not None
        dt = self.t_s - ev["t_s"]
        cell = self._cell()
        cut_since = cell is not None and cell.injected_t_s is not None and self.phase == "cut"
        if dt > SLACK_WATCH_S or (cut_since and ev["after"] == "repair"):
            self._settling = None  # a new cut's own low tension is not slack
            return
        ev["watched_s"] = round(dt, 2)  # short when the run ends first
        r = self.state.r if self.state is not None else [1] * len(frame.tension_n)
        for m, f, l, rj in zip(self.spec.muscles, frame.tension_n, frame.length_mm, r,
                               strict=True):  # fmt: skip
            if rj and f < self.f_low_n:
                ev["low_until_s"][str(m.number)] = round(dt, 2)
                start = self._low_from_mm.setdefault(m.number, l)
                wound = round(max(abs(start - l), ev["wound_mm"].get(str(m.number), 0.0)), 1)
                ev["wound_mm"][str(m.number)] = wound
            else:
                self._low_from_mm.pop(m.number, None)

    def _ask(self, service: str, op: str, msg: Any, timeout_s: float = 5.0) -> Reply:
        """One step of the repair; a service busy with a verification (a synergist the cut
        left slack for a moment, pulled and cleared) is asked again for up to 20 s."""
        end = time.monotonic() + 20.0
        while True:
            reply: Reply = self.request(service, op, msg, Reply, timeout_s=timeout_s)
            if reply.ok:
                return reply
            if reply.code is not ReplyCode.BUSY or time.monotonic() > end:
                raise RuntimeError(f"{service}/{op} refused: {reply.error}")
            self.busy_retries += 1
            self.stop_event.wait(0.5)

    def _status(self, name: str) -> Status | None:
        try:
            st: Status = self.request(name, "status", None, Status, timeout_s=2.0)
            return st
        except RequestError:
            return None

    def _poll_detector(self) -> None:
        while not self.done.is_set() and not self.stop_event.is_set():
            st = self._status("detector")
            if st is not None:
                self.detector = st.detail
            self.stop_event.wait(0.25)

    def _send_target(self, t_ns: int) -> None:
        assert self.spec is not None
        theta = sample_postures(self.spec, 1, self.rng)[0]
        cell = self._cell()
        bending = cell is not None and bool(cell.bend)
        bending = bending and self.phase in ("wait", "restarting", "restarted")
        if cell is not None and bending:
            for joint, angle in cell.bend.items():
                d = self.spec.joint_names.index(joint)
                theta[d] = self._bent_target(d, angle)
        self._bend_sent = bending
        self.target_seq += 1
        self.targets.put(
            JointTarget(seq=self.target_seq, t_ns=t_ns, theta_ref_rad=[float(x) for x in theta])
        )
        self.next_target_s = self.t_s + 3.0
