"""The box task as data: the box, its waypoints, the run's schedule, and when the box drops.

The left arm (arm5) holds one side of a box; an ideal right hand holds the other and follows the
plan exactly. The box is ``BOX_WIDTH_M`` wide and its left half, ``PAYLOAD_KG``, hangs at the left
hand: a point mass at the tip of the forearm (the twin's ``payload_mass`` effect on the last
body, switched on when the hand takes the box and off when it puts it down or drops it). The hand
follows the waypoints in joint space through the controller, each target carrying the gravity
torque of the arm with the box (the geometric model of the loaded arm), as a planned load.

The planned hand moves as the controller moves its commands: linearly from one waypoint to the
next over ``MOVE_S``, then still. Both hands grasp the box where they are once the left one has
settled under the load, the box level; from then on the right hand moves exactly as planned. The
box tilts by atan(Δh / w), Δh the left hand's height error against its plan (less the offset it
had at the grasp); it is dropped when the tilt passes ``DROP_TILT_DEG`` or the hand's horizontal
error passes ``DROP_HORIZONTAL_M`` at any frame of the held window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from robot.geometry import GeometricModel
from schemas.robot import RobotSpec

BOX_WIDTH_M = 0.4
PAYLOAD_KG = 1.5
DROP_TILT_DEG = 10.0
DROP_HORIZONTAL_M = 0.05
MOVE_S = 2.0  # the controller's move_s: a target's l_ref is sent over it
CUT_MUSCLE = 9
SPREAD_RAD = 0.3  # the random motion's reach around the task's postures
# joint space (S-p, S-r, S-y, E-p, E-y) [rad]: the hand low in front with the elbow bent, lifted
# by the shoulder (9 cm up), carried forward with the elbow opening, and put down again. No
# waypoint turns the shoulder's yaw: the controller does not hold S-y under the load (a carry
# that turned it by 0.3 rad left S-y at its -0.45 rad limit, experiments/README.md)
GRASP = (0.2, 0.1, 0.0, 1.3, 0.0)
WAYPOINTS: tuple[tuple[str, tuple[float, ...]], ...] = (
    ("lift", (0.45, 0.1, 0.0, 1.3, 0.0)),
    ("carry", (0.6, 0.1, 0.0, 1.0, 0.0)),
    ("lower", (0.2, 0.1, 0.0, 1.2, 0.0)),
)

EventKind = Literal["payload_on", "payload_off", "cut"]


class BoxTaskError(ValueError):
    """A box task that cannot be run (a robot without the arm's joints, a bad phase length)."""


@dataclass(frozen=True)
class Target:
    t_s: float
    theta_rad: tuple[float, ...]
    tau_nm: tuple[float, ...] | None = None  # the planned load (the box held); None: the arm's


@dataclass(frozen=True)
class Event:
    t_s: float
    kind: EventKind
    name: str


@dataclass
class Window:
    """One box task: held (judged) from ``t_from_s`` to ``t_to_s``; ``moves`` plan the hand."""

    name: str
    t_take_s: float
    t_from_s: float
    t_to_s: float
    moves: list[tuple[float, np.ndarray, np.ndarray]] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)

    def theta_plan(self, t_s: float) -> np.ndarray:
        """The planned joint angles at ``t_s``: the move under way, or the last one's end."""
        theta = self.moves[0][1]
        for t0, a, b in self.moves:
            if t_s < t0:
                break
            theta = a + min(1.0, (t_s - t0) / MOVE_S) * (b - a)
        return theta


@dataclass
class Hand:
    """The left hand (the forearm's tip) by the geometric model's kinematics."""

    spec: RobotSpec
    geo: GeometricModel = field(init=False)

    def __post_init__(self) -> None:
        names = [j.name for j in self.spec.joints]
        if len(GRASP) != self.spec.D:
            raise BoxTaskError(f"the box task needs arm5's 5 joints; {self.spec.name} has {names}")
        self.geo = GeometricModel(self.spec)
        self.tip = np.asarray(self.spec.bodies[-1].visual_to_m, dtype=float)
        self.last = self.spec.bodies[-1].name

    def position(self, theta_rad: np.ndarray) -> np.ndarray:
        R, p = self.geo.body_frames(np.asarray(theta_rad, dtype=float)[None, :])[self.last]
        return np.asarray(p[0] + R[0] @ self.tip)

    def errors(self, theta_rad: np.ndarray, theta_plan: np.ndarray) -> tuple[float, float]:
        """(tilt [deg], horizontal error [m]) of the box for the hand at ``theta_rad``."""
        return box_errors(self.position(theta_rad), self.position(theta_plan))


def box_errors(hand_m: np.ndarray, plan_m: np.ndarray) -> tuple[float, float]:
    """(tilt [deg], horizontal error [m]) for the left hand at ``hand_m``, planned at ``plan_m``
    (the right hand is at its plan: the tilt is the left hand's height error over the width)."""
    d = np.asarray(hand_m, dtype=float) - np.asarray(plan_m, dtype=float)
    return tilt_deg(float(d[2])), float(math.hypot(d[0], d[1]))


def tilt_deg(dh_m: float, width_m: float = BOX_WIDTH_M) -> float:
    """The box's tilt [deg] for the left hand ``dh_m`` off its planned height (signed)."""
    return math.degrees(math.atan2(dh_m, width_m))


def dropped(tilt: float, horizontal_m: float) -> bool:
    """The drop criterion for one frame."""
    return abs(tilt) > DROP_TILT_DEG or horizontal_m > DROP_HORIZONTAL_M


def workspace_postures(
    spec: RobotSpec, n: int, rng: np.random.Generator, spread_rad: float | None
) -> np.ndarray:
    """Random postures around the task's (the box of its postures widened by ``spread_rad``,
    inside the ranges' 10 % margins); None: the robot's whole posture sampler."""
    from robot.postures import sample_postures

    if spread_rad is None:
        return sample_postures(spec, n, rng)
    lo, hi = np.array(spec.joint_ranges_rad()).T
    margin = 0.1 * (hi - lo)
    pts = np.array([GRASP, *(th for _, th in WAYPOINTS)])
    a = np.maximum(pts.min(axis=0) - spread_rad, lo + margin)
    b = np.minimum(pts.max(axis=0) + spread_rad, hi - margin)
    return rng.uniform(a, b, size=(n, spec.D))


@dataclass
class Schedule:
    """Every target and event of one run, in plant time, and its two box windows."""

    targets: list[Target]
    events: list[Event]
    windows: list[Window]
    t_cut_s: float
    t_end_s: float
    phases: list[tuple[str, float]]  # (name, start [s])


def build_schedule(
    spec: RobotSpec,
    seed: int,
    learn_s: float = 60.0,
    relearn_s: float = 120.0,
    hold_s: float = 5.0,
    rest_s: float = 1.5,
    take_s: float = 2.5,
    spread_rad: float | None = SPREAD_RAD,
) -> Schedule:
    """Intact learning, the box task, #9 cut at rest, random motion, the box task again; the
    random motion is ``spread_rad`` around the task's postures (None: the whole range)."""
    from sim_plant.effects import make_effect

    if min(learn_s, relearn_s, hold_s, rest_s, take_s) < 0:
        raise BoxTaskError("phase lengths must be ≥ 0")
    loaded = GeometricModel(make_effect("payload_mass", mass_kg=PAYLOAD_KG, body=0).on_spec(spec))
    rng = np.random.default_rng(seed)
    targets: list[Target] = []
    events: list[Event] = []
    windows: list[Window] = []
    phases: list[tuple[str, float]] = []
    per = MOVE_S + 1.0

    def random_motion(t: float, duration: float) -> float:
        for th in workspace_postures(spec, max(1, round(duration / per)), rng, spread_rad):
            targets.append(Target(t, tuple(float(x) for x in th)))
            t += per
        return t

    def box_task(t: float, name: str) -> float:
        phases.append((name, t))
        targets.append(Target(t, GRASP))
        t += MOVE_S + rest_s
        events.append(Event(t, "payload_on", name))
        tau = tuple(float(x) for x in loaded.tau_ref_nm(np.asarray(GRASP)[None, :])[0])
        targets.append(Target(t, GRASP, tau))
        win = Window(name, t, t + take_s, 0.0)
        t += take_s
        prev = np.asarray(GRASP)
        for label, th in WAYPOINTS:
            theta = np.asarray(th)
            tau = tuple(float(x) for x in loaded.tau_ref_nm(theta[None, :])[0])
            targets.append(Target(t, th, tau))
            win.moves.append((t, prev, theta))
            win.labels.append(label)
            prev, t = theta, t + MOVE_S + rest_s
        win.t_to_s = t
        windows.append(win)
        events.append(Event(t, "payload_off", name))
        targets.append(Target(t, tuple(float(x) for x in prev)))  # put down: the bare arm's load
        return t

    phases.append(("learn", 0.0))
    t = random_motion(0.0, learn_s)
    t = box_task(t, "box_intact")
    phases.append(("cut", t))
    targets.append(Target(t, GRASP))
    t_cut = t + MOVE_S + rest_s
    events.append(Event(t_cut, "cut", f"#{CUT_MUSCLE}"))
    phases.append(("relearn", t_cut + hold_s))
    t = random_motion(t_cut + hold_s, relearn_s)
    t = box_task(t, "box_after_cut")
    phases.append(("end", t + 1.0))
    return Schedule(targets, events, windows, t_cut, t + 1.0, phases)
