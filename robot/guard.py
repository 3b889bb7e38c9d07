"""The model-free rupture guard: a cut wire or a dead motor seen from the first frame on.

Stiffness control never commands less than f_bias: f_send = f_bias + max(0, K (l − l_ref)). An
intact, powered muscle therefore carries about f_bias or more at rest, and dips below it only
while the joint shortens its route faster than the motor winds in. A broken muscle has a
physical signature that needs no learned model:

- (a) the wire cut: the tension collapses to ≈ 0 while the motor winds in towards its over-wind
  stop (l_ref − Δl_max);
- (b) the wire's end off: the tension collapses while the motor winds the slack in, until the
  wire catches short of l_ref;
- motor off: the wire stays attached but nothing pulls it; its tension is only the motor's
  friction and damping as the joint drives it.

A muscle whose tension stays under ``low_frac`` · f_bias for ``alarm_frames`` frames in a row is
raised; one under it at all is *suspect* (its frames must not teach any statistics). A muscle the
verifier cleared as (c) is muted until its tension is back over the threshold for
``alarm_frames`` frames: the alarm that persists is not news. Ruptured muscles (r_j = 0) are not
watched. After a repair, or a (b) verdict that moved a length origin, the guard raises nothing
for ``settle_frames``: the muscle is re-tensioned or re-zeroed and the controller re-plans for
the whole robot, and a synergist goes slack for a moment, which is not a break (its frames stay
suspect). A cut in that window that keeps its tension at 0 ((a), motor off) is raised when it
ends. A wire end that comes off and catches again within it (b) is taut again by then; so a
muscle that, while low in the window, wound in more than ``wind_mm`` (the description's
dl_verify_thre_mm, past which the pull test reads (b)) since its tension fell, beyond what its
route shortened meanwhile (``for_robot``: robot.geometry's straight lines), is suspect from
then on, taut or not, and raised when the window ends and on every frame after, until a verdict
on it. A (b) winds its whole slack (57 mm in the paper's), a cut wire towards the over-wind
stop; a synergist that went slack winds a few millimetres more than its route shortened
meanwhile. It is pulled once the window is over, when the new plan has settled: a pull on a
muscle still slack from the re-plan can read (b). The thresholds come from the robot's
description alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robot.geometry import GeometricModel
from schemas.robot import ControlSpec, RobotSpec

LOW_FRAC = 0.2  # of f_bias: intact muscles in fast motion stay well over it on both twins
ALARM_FRAMES = 10  # one tenth of a second at 100 Hz
SETTLE_FRAMES = 200  # two seconds at 100 Hz


@dataclass(frozen=True)
class GuardCheck:
    """What the guard saw in one frame (0-based muscle indices)."""

    raised: list[int]  # low for alarm_frames frames in a row: a rupture until the verifier says
    suspect: list[int]  # low now (raised ones included): keep this frame out of the statistics
    low_frames: np.ndarray  # (M,) consecutive low frames per muscle


@dataclass
class RuptureGuard:
    """Per-muscle low-tension counters; ``check`` once per sensor frame."""

    f_low_n: float
    alarm_frames: int = ALARM_FRAMES
    low: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    recovered: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    muted: set[int] = field(default_factory=set)
    settle_frames: int = SETTLE_FRAMES
    quiet: int = 0  # frames left in which nothing is raised
    wind_mm: float = float("inf")
    low_from_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))  # length when it fell
    wound: set[int] = field(default_factory=set)  # wound past wind_mm while low in the window
    pending: set[int] = field(default_factory=set)  # wound far, raised until a verdict on it
    routes: GeometricModel | None = None  # route lengths, to tell winding from the joint's motion

    @classmethod
    def for_control(
        cls,
        control: ControlSpec,
        low_frac: float = LOW_FRAC,
        alarm_frames: int = ALARM_FRAMES,
        settle_frames: int = SETTLE_FRAMES,
    ) -> RuptureGuard:
        if not 0.0 < low_frac < 1.0:
            raise ValueError(f"low_frac must be in (0, 1), got {low_frac}")
        if alarm_frames < 1:
            raise ValueError(f"alarm_frames must be at least 1, got {alarm_frames}")
        if settle_frames < 0:
            raise ValueError(f"settle_frames must be at least 0, got {settle_frames}")
        return cls(
            low_frac * control.f_bias_n,
            alarm_frames,
            settle_frames=settle_frames,
            wind_mm=control.dl_verify_thre_mm,
        )

    @classmethod
    def for_robot(
        cls,
        spec: RobotSpec,
        low_frac: float = LOW_FRAC,
        alarm_frames: int = ALARM_FRAMES,
        settle_frames: int = SETTLE_FRAMES,
    ) -> RuptureGuard:
        """The guard of ``spec``'s muscles; the settling window's wind-in is measured against
        the route (straight lines, robot.geometry), so what the joint's motion shortened is not
        counted."""
        guard = cls.for_control(spec.control, low_frac, alarm_frames, settle_frames)
        guard.routes = GeometricModel(spec)
        return guard

    @classmethod
    def off(cls) -> RuptureGuard:
        """A guard that never calls a muscle low (the learned detector alone, e.g. offline)."""
        return cls(float("-inf"))

    def check(
        self,
        tension_n: object,
        r: object | None = None,
        length_mm: object | None = None,
        theta_rad: object | None = None,
    ) -> GuardCheck:
        """One frame. With ``length_mm`` (the measured lengths) a muscle that winds in past
        ``wind_mm`` while low in the settling window is raised when the window ends; with
        ``theta_rad`` too, and ``routes``, beyond what its route shortened meanwhile."""
        f = np.asarray(tension_n, dtype=float).reshape(-1)
        if self.low.shape != f.shape:
            self.low = np.zeros(f.shape, dtype=int)
            self.recovered = np.zeros(f.shape, dtype=int)
            self.low_from_mm = np.full(f.shape, np.nan)
        watched = np.ones(f.shape, dtype=bool) if r is None else np.asarray(r).reshape(-1) > 0
        is_low = (f < self.f_low_n) & watched
        self.low = np.where(is_low, self.low + 1, 0)
        if length_mm is not None:
            self._follow_wind(np.asarray(length_mm, dtype=float).reshape(-1), is_low, theta_rad)
        self.recovered = np.where(is_low, 0, self.recovered + 1)
        for j in list(self.muted):
            if self.recovered[j] >= self.alarm_frames:
                self.muted.discard(j)  # its tension is back: a new collapse is news again
        raised = [
            int(j) for j in np.flatnonzero(self.low >= self.alarm_frames) if j not in self.muted
        ]
        if self.quiet > 0:
            self.quiet -= 1
            raised = []
            if self.quiet == 0:  # the window ends: what wound in far in it is raised from now
                self.pending |= self.wound
                self.wound.clear()
        if self.quiet == 0 and self.pending:
            # raised on every frame until a verdict on it (``forget``, ``clear``) or r_j = 0
            self.pending = {j for j in self.pending if watched[j] and j not in self.muted}
            raised = sorted(set(raised) | self.pending)
        # a muscle that wound in far in the window is suspect until its verdict, taut or not:
        # a (b) that caught again must not teach the statistics either
        low = {int(j) for j in np.flatnonzero(is_low)}
        suspect = sorted((low | self.wound | self.pending) - self.muted)
        return GuardCheck(raised, suspect, self.low.copy())

    def _follow_wind(self, l_mm: np.ndarray, is_low: np.ndarray, theta_rad: object) -> None:
        """How far each low muscle has wound in since its tension fell, noted in the window:
        the fall of its reading less its route (l − route(θ)), or of the reading alone without
        routes."""
        if l_mm.shape != is_low.shape:
            return
        if self.quiet == 0 or not is_low.any():  # only the window's winding is looked at
            self.low_from_mm = np.full(l_mm.shape, np.nan)
            return
        slack = l_mm
        if self.routes is not None:
            if theta_rad is None:
                return  # no posture in this frame: the wind-in waits for the next
            theta = np.asarray(theta_rad, dtype=float).reshape(1, -1)
            slack = l_mm - self.routes.route_lengths_mm(theta)[0]
        start = np.where(np.isnan(self.low_from_mm), slack, self.low_from_mm)
        self.low_from_mm = np.where(is_low, start, np.nan)
        far = is_low & (start - slack > self.wind_mm)
        self.wound |= {int(j) for j in np.flatnonzero(far)}

    def settle(self) -> None:
        """A repair: raise nothing for ``settle_frames`` frames. How far a muscle winds is
        measured from here on (a repair or a (b) re-zeroes an encoder); a muscle already noted
        as wound far is still raised, when this window ends."""
        self.quiet = self.settle_frames
        self.low_from_mm = np.full(self.low_from_mm.shape, np.nan)

    def clear(self, j: int) -> None:
        """Muscle ``j`` was found working (c): quiet until its tension has recovered."""
        self.muted.add(int(j))
        self.forget(j)

    def forget(self, j: int) -> None:
        """A verdict on muscle ``j``: what it wound in the window is answered."""
        self.wound.discard(int(j))
        self.pending.discard(int(j))

    def reset(self) -> None:
        self.low = np.zeros(0, dtype=int)
        self.recovered = np.zeros(0, dtype=int)
        self.low_from_mm = np.zeros(0)
        self.muted.clear()
        self.wound.clear()
        self.pending.clear()
