"""The box task's driver: a bus client that plays one run's schedule on the running system.

Like the demo's driver it is ``scenario`` on the bus and moves on with the sensor frames, so a
lock-step run goes as fast as the services answer. Each target is published ``lead_s`` ahead with
the plant time it takes effect from; the twin's controls (the payload on and off, the cut) go to
the sim gateway from a thread, answered between two frames. Every frame of a box window is judged
(``experiments.box.task``) against the hand's offset from its plan at the window's first frame
(both hands grasp the box where they are, level), and the first that drops the box is its drop
time; the load stays on the hand to the put-down, so the whole task is measured.

Beside the verdict it keeps what explains one: the cut muscle's measured and predicted length and
tension (the latest model's h_dec(h_enc,i(θ, f)) and h_dec(h_enc,iii(θ, l)), once a second), the
arm's joint error at the end of every target, the rupture states and the alarms.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bus import RequestError, ServiceBase
from bus.model_codec import decode_model
from experiments.box.task import (
    CUT_MUSCLE,
    PAYLOAD_KG,
    Event,
    Hand,
    Schedule,
    Window,
    box_errors,
    dropped,
)
from experiments.harness.driver import ScenarioSettings
from rmae.infer import predict
from rmae.model import RmaeModel
from schemas import keys
from schemas.messages import (
    AnomalyReport,
    JointTarget,
    ModelUpdate,
    Reply,
    RuptureState,
    SensorFrame,
    SimEffectRequest,
    SimRuptureRequest,
)

log = logging.getLogger("experiments.box")
PAYLOAD: dict[str, float | int | bool | str] = {"mass_kg": PAYLOAD_KG, "body": 0}


@dataclass
class Judged:
    """One box window's frames: the worst tilt and horizontal error, and the drop."""

    window: Window
    max_tilt_deg: float = 0.0
    max_horizontal_m: float = 0.0
    t_drop_s: float | None = None
    # the hand's offset from its plan at the window's first frame: both hands grasp the box
    # where they are, level; from then on the ideal right hand moves as planned
    offset_m: np.ndarray | None = None
    trace: list[tuple[float, float, float]] = field(default_factory=list)  # t, tilt, horiz
    waypoint_errors: list[dict[str, Any]] = field(default_factory=list)

    def result(self) -> dict[str, Any]:
        w = self.window
        return {
            "success": self.t_drop_s is None,
            "max_tilt_deg": round(self.max_tilt_deg, 3),
            "max_horizontal_cm": round(100.0 * self.max_horizontal_m, 3),
            "t_drop_s": None if self.t_drop_s is None else round(self.t_drop_s, 3),
            "t_drop_into_task_s": None
            if self.t_drop_s is None
            else round(self.t_drop_s - w.t_from_s, 3),
            "held_s": [round(w.t_from_s, 2), round(w.t_to_s, 2)],
            "waypoint_errors": self.waypoint_errors,
        }


class BoxDriver(ServiceBase[ScenarioSettings]):
    name = "scenario"

    def __init__(self, settings: ScenarioSettings, schedule: Schedule, **kw: Any) -> None:
        super().__init__(settings, **kw)
        self.schedule = schedule
        self.lock = threading.Lock()
        self.done = threading.Event()
        self.error: str | None = None
        self.lead_s = 1.0
        self.t0_ns: int | None = None
        self.t_s = 0.0
        self.next_target = 0
        self.next_event = 0
        self.target_seq = 0
        self.judged = [Judged(w) for w in schedule.windows]
        self.hand: Hand | None = None
        self.model: RmaeModel | None = None
        self.state: RuptureState | None = None
        self.events: list[dict[str, Any]] = []  # the run's timeline
        self.theta_trace: list[tuple[float, list[float]]] = []  # 10 Hz
        self.joint_errors: list[tuple[float, float]] = []  # (t, ‖θ_ref − θ‖) at each target's end
        self.cut_muscle: list[dict[str, Any]] = []  # #9 measured and predicted, once a second
        self.alarmed: set[int] = set()

    # --- wiring --------------------------------------------------------------------------------
    def setup(self) -> None:
        self.wait_for_spec()
        r = self.robot
        assert self.spec is not None
        self.hand = Hand(self.spec)
        self.targets = self.publisher(keys.target(r), JointTarget)
        self.subscribe_latched(keys.rupture(r), RuptureState, self.on_rupture)
        self.subscribe_latched(keys.model(r), ModelUpdate, self.on_model)
        self.subscribe(keys.anomaly(r), AnomalyReport, self.on_anomaly, capacity=2048)

    def start(self) -> None:
        self.subscribe(keys.sensors(self.robot), SensorFrame, self.on_frame, capacity=2048)

    def _event(self, event: str, **detail: Any) -> None:
        self.events.append({"t_s": round(self.t_s, 3), "event": event, **detail})

    # --- inputs --------------------------------------------------------------------------------
    def on_model(self, update: ModelUpdate) -> None:
        assert self.spec is not None
        model = decode_model(update, self.spec)  # outside the lock: a frame need not wait
        with self.lock:
            self.model = model

    def on_rupture(self, state: RuptureState) -> None:
        with self.lock:
            if self.state is None or state.version > self.state.version:
                if state.version > 0:
                    self._event("rupture_state", states=list(state.states), r=list(state.r))
                self.state = state

    def on_anomaly(self, rep: AnomalyReport) -> None:
        with self.lock:
            new = set(rep.flagged) - self.alarmed
            self.alarmed = set(rep.flagged)
            if new and self.t0_ns is not None:
                self._event("alarm", flagged=sorted(new), by={n: rep.raised_by(n) for n in new})

    def on_frame(self, frame: SensorFrame) -> None:
        if self.done.is_set() or frame.theta_rad is None:
            return
        try:
            with self.lock:
                self._step(frame)
        except Exception as exc:  # a broken driver must end the run, not hang it
            log.exception("box driver failed")
            self.error = repr(exc)
            self.done.set()

    # --- one frame -----------------------------------------------------------------------------
    def _step(self, frame: SensorFrame) -> None:
        if self.t0_ns is None:
            self.t0_ns = frame.t_ns
        t = self.t_s = (frame.t_ns - self.t0_ns) * 1e-9
        theta = np.asarray(frame.theta_rad, dtype=float)
        sched = self.schedule
        while self.next_target < len(sched.targets) and (
            sched.targets[self.next_target].t_s - self.lead_s <= t
        ):
            self._publish(self.next_target)
            self.next_target += 1
        self._target_errors(t, theta)
        while self.next_event < len(sched.events) and sched.events[self.next_event].t_s <= t:
            self._fire(sched.events[self.next_event])
            self.next_event += 1
        for j in self.judged:
            if j.window.t_from_s <= t <= j.window.t_to_s:
                self._judge(j, t, theta)
        if not self.theta_trace or t - self.theta_trace[-1][0] >= 0.1:
            self.theta_trace.append((t, [float(x) for x in theta]))
        if not self.cut_muscle or t - self.cut_muscle[-1]["t_s"] >= 1.0:
            self._cut_muscle(t, frame)
        if t >= sched.t_end_s:
            self.done.set()

    def _publish(self, k: int) -> None:
        assert self.t0_ns is not None
        tg = self.schedule.targets[k]
        self.target_seq += 1
        self.targets.put(
            JointTarget(
                seq=self.target_seq,
                t_ns=self.t0_ns + int(round(tg.t_s * 1e9)),
                theta_ref_rad=list(tg.theta_rad),
                tau_ref_nm=None if tg.tau_nm is None else list(tg.tau_nm),
                source="scenario",
            )
        )

    def _target_errors(self, t: float, theta: np.ndarray) -> None:
        """The joint error of the target that ends at this frame (the next one begins)."""
        tg = self.schedule.targets
        k = len(self.joint_errors)
        if k + 1 < len(tg) and t >= tg[k + 1].t_s:
            err = float(np.linalg.norm(np.asarray(tg[k].theta_rad) - theta))
            self.joint_errors.append((round(t, 3), round(err, 5)))
            for j in self.judged:
                w = j.window
                for (t0, _, b), label in zip(w.moves, w.labels, strict=True):
                    if t0 == tg[k].t_s:
                        assert self.hand is not None
                        off = np.zeros(3) if j.offset_m is None else j.offset_m
                        here = self.hand.position(theta) - off
                        tilt, horiz = box_errors(here, self.hand.position(b))
                        j.waypoint_errors.append(
                            {
                                "waypoint": label,
                                "joint_rad": round(err, 4),
                                "tilt_deg": round(tilt, 3),
                                "horizontal_cm": round(100.0 * horiz, 3),
                            }
                        )

    def _judge(self, j: Judged, t: float, theta: np.ndarray) -> None:
        assert self.hand is not None
        here, plan = self.hand.position(theta), self.hand.position(j.window.theta_plan(t))
        if j.offset_m is None:
            j.offset_m = here - plan
        tilt, horiz = box_errors(here - j.offset_m, plan)
        j.max_tilt_deg = max(j.max_tilt_deg, abs(tilt))
        j.max_horizontal_m = max(j.max_horizontal_m, horiz)
        if not j.trace or t - j.trace[-1][0] >= 0.02:
            j.trace.append((round(t, 3), round(tilt, 3), round(horiz, 4)))
        if j.t_drop_s is None and dropped(tilt, horiz):
            j.t_drop_s = t
            # the load stays on the hand to the put-down, so that the whole task is measured
            self._event("box_dropped", task=j.window.name, tilt_deg=tilt, horizontal_m=horiz)

    def _cut_muscle(self, t: float, frame: SensorFrame) -> None:
        """The cut muscle's reading and what the latest model predicts of it."""
        i = CUT_MUSCLE - 1
        entry: dict[str, Any] = {
            "t_s": round(t, 3),
            "l_mm": round(frame.length_mm[i], 3),
            "f_n": round(frame.tension_n[i], 3),
        }
        if self.model is not None:
            th, f, l = frame.theta_rad, frame.tension_n, frame.length_mm
            entry["l_pred_mm"] = round(float(predict(self.model, "i", th, f).l_mm[i]), 3)
            entry["f_pred_n"] = round(float(predict(self.model, "iii", th, None, l).f_n[i]), 3)
            entry["model_version"] = self.model.version
        self.cut_muscle.append(entry)

    # --- the twin's controls -------------------------------------------------------------------
    def _fire(self, ev: Event) -> None:
        if ev.kind == "cut":
            req: Any = SimRuptureRequest(muscle=CUT_MUSCLE, kind="a")
            op = "sim_rupture"
        else:
            on = ev.kind == "payload_on"
            params = dict(PAYLOAD) if on else {}
            req = SimEffectRequest(name="payload_mass", params=params, enable=on)
            op = "sim_effect"
        self._event(ev.kind, task=ev.name)
        threading.Thread(target=self._ask, args=(op, req, ev.kind), daemon=True).start()

    def _ask(self, op: str, req: Any, what: str) -> None:
        try:
            reply = self.request("gateway", op, req, Reply, timeout_s=5.0)
            ok, err = reply.ok, reply.error
        except RequestError as exc:
            ok, err = False, str(exc)
        if not ok:
            self.error = f"{what} ({op}) failed: {err}"
            self.done.set()
