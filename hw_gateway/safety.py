"""Command arbitration, safety limits and the watchdog of the gateway: pure logic, no bus, no plant.

A length command reaches the plant only if it comes from the current authority (the controller by
default, the verifier while it verifies), is well formed, finite and fresh: it answers a frame this
gateway published within the watchdog's timeout, newer than the last one its source was applied
for. It is then limited to the commandable range, to the largest change rate and so that the
stiffness law cannot ask for more than the largest tension. Malformed, stale or foreign commands
are refused whole and never actuate; limited ones are applied clipped. Every refusal and every
clip is counted by reason.
"""

from __future__ import annotations

import enum
import logging
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from schemas.robot import ControlSpec

log = logging.getLogger("hw_gateway.safety")

DEFAULT_AUTHORITY = "controller"


class Refusal(enum.StrEnum):
    NOT_AUTHORITY = "not_authority"
    WRONG_SHAPE = "wrong_shape"
    NOT_FINITE = "not_finite"
    INACTIVE = "inactive"
    STALE = "stale"  # answers a frame older than the watchdog's timeout
    REPLAYED = "replayed"  # answers a frame no newer than one its source was applied for
    UNKNOWN_FRAME = "unknown_frame"  # answers a frame not published yet (an earlier gateway's)


class Clip(enum.StrEnum):
    RANGE = "range"
    RATE = "rate"
    TENSION = "tension"


@dataclass(frozen=True)
class Decision:
    """The outcome of one command: applied (possibly clipped) or refused, never both."""

    l_ref_mm: np.ndarray | None
    refused: Refusal | None = None
    clipped: tuple[Clip, ...] = ()

    @property
    def applied(self) -> bool:
        return self.refused is None


@dataclass
class Authority:
    """Who may command the lengths. Only the holder can hand it back."""

    holder: str = DEFAULT_AUTHORITY
    default: str = DEFAULT_AUTHORITY

    def take(self, source: str) -> bool:
        if self.holder not in (self.default, source):
            return False  # someone else already verifies; the controller cannot be overruled twice
        self.holder = source
        return True

    def release(self, source: str) -> bool:
        if self.holder != source:
            return False
        self.holder = self.default
        return True


@dataclass
class SafetyLimits:
    """The limits of ``ControlSpec`` in the form the filter applies them."""

    length_min_mm: float
    length_max_mm: float
    rate_max_mm_per_s: float
    tension_max_n: float
    f_bias_n: float
    k_stiff_n_per_mm: float

    @classmethod
    def from_control(cls, c: ControlSpec) -> SafetyLimits:
        lo, hi = c.length_range_mm
        return cls(
            lo, hi, c.length_rate_max_mm_per_s, c.tension_max_n, c.f_bias_n, c.k_stiff_n_per_mm
        )

    def limit(
        self, l_ref_mm: np.ndarray, l_cur_mm: np.ndarray, last_mm: np.ndarray | None, dt_s: float
    ) -> tuple[np.ndarray, tuple[Clip, ...]]:
        clips: list[Clip] = []
        out = np.clip(l_ref_mm, self.length_min_mm, self.length_max_mm)
        if not np.array_equal(out, l_ref_mm):
            clips.append(Clip.RANGE)
        base = l_cur_mm if last_mm is None else last_mm
        step = self.rate_max_mm_per_s * dt_s
        limited = np.clip(out, base - step, base + step)
        if not np.array_equal(limited, out):
            clips.append(Clip.RATE)
        # f_send = f_bias + K (l_cur - l_ref) <= tension_max  <=>  l_ref >= l_cur - (fmax - fb)/K,
        # less two rate steps of headroom: within a period the wire may pull out by as much as
        # the motor may wind, and the motor's own inertia carries the wire tension past f_send
        # (the twin's true tension is what is judged, README "Reliability and security")
        headroom = self.tension_max_n - self.f_bias_n - 2.0 * self.k_stiff_n_per_mm * step
        floor = l_cur_mm - max(0.0, headroom) / self.k_stiff_n_per_mm
        safe = np.maximum(limited, floor)
        if not np.array_equal(safe, limited):
            clips.append(Clip.TENSION)
        return safe, tuple(clips)


@dataclass
class Watchdog:
    """Says when the authority has gone quiet for longer than ``timeout_s`` (plant or wall time)."""

    timeout_s: float
    last_feed_s: float | None = None
    holding: bool = False
    trips: int = 0

    def feed(self, t_s: float) -> bool:
        """Record a command at ``t_s``; True when this ends a hold."""
        self.last_feed_s = t_s
        if self.holding:
            self.holding = False
            return True
        return False

    def poll(self, t_s: float) -> bool:
        """True exactly when a hold starts at ``t_s``."""
        if self.holding:
            return False
        if self.last_feed_s is None:  # armed by the first poll: silence from the start counts too
            self.last_feed_s = t_s
        if t_s - self.last_feed_s <= self.timeout_s:
            return False
        self.holding, self.trips = True, self.trips + 1
        return True


@dataclass
class Arbiter:
    """Authority + limits + watchdog, with counters: what the gateway consults for every command."""

    limits: SafetyLimits
    period_s: float
    watchdog: Watchdog
    authority: Authority = field(default_factory=Authority)
    refusals: Counter[str] = field(default_factory=Counter)
    clips: Counter[str] = field(default_factory=Counter)
    applied: int = 0
    applied_by: Counter[str] = field(default_factory=Counter)  # applied commands per source
    last_applied_mm: np.ndarray | None = None
    last_applied_t_s: float | None = None
    period_base_mm: np.ndarray | None = None  # the applied lengths as the current period began
    # per source, the latest frame seq a command of it was applied for (replays are refused)
    answered: dict[str, int] = field(default_factory=dict)
    holders_lost: int = 0  # authority handed back because its holder left the bus

    @classmethod
    def for_control(cls, c: ControlSpec, watchdog_timeout_s: float) -> Arbiter:
        return cls(SafetyLimits.from_control(c), c.period_s, Watchdog(watchdog_timeout_s))

    def submit(
        self,
        source: str,
        l_ref_mm: object,
        l_cur_mm: np.ndarray,
        t_s: float,
        active: bool = True,
        frames: tuple[int, int] | None = None,
    ) -> Decision:
        """``frames``: (the frame seq the command answers, the latest frame seq published); None
        skips the freshness check (a caller without frames)."""
        refusal, arr = self._screen(source, l_ref_mm, l_cur_mm.shape, active)
        if refusal is None and frames is not None:
            refusal = self._fresh(source, *frames)
        if refusal is not None:
            self.refusals[refusal.value] += 1
            return Decision(None, refusal)
        assert arr is not None
        if self.last_applied_t_s is None or t_s > self.last_applied_t_s:
            # a new period: what the plant holds now is the base of this period's step
            self.period_base_mm = self.last_applied_mm
        # one period's step whatever the gap since the last command: the plant makes the whole
        # change within the coming period (a gap of five periods must not allow five steps at
        # once), and a second command within a period starts from the same base as the first
        safe, clipped = self.limits.limit(arr, l_cur_mm, self.period_base_mm, self.period_s)
        for c in clipped:
            self.clips[c.value] += 1
        self.applied += 1
        self.applied_by[source] += 1
        self.last_applied_mm, self.last_applied_t_s = safe, t_s
        if frames is not None:
            self.answered[source] = frames[0]
        if self.watchdog.feed(t_s):
            log.warning("watchdog: commands from %s again at t=%.3f s, hold ended", source, t_s)
        return Decision(safe, None, clipped)

    def hold_command(self, l_cur_mm: np.ndarray, t_s: float) -> np.ndarray | None:
        """The posture-holding command while the watchdog holds, else None."""
        if self.watchdog.poll(t_s):
            log.warning(
                "watchdog: no command from %s for %.3f s at t=%.3f s: holding posture",
                self.authority.holder,
                self.watchdog.timeout_s,
                t_s,
            )
        if not self.watchdog.holding:
            return None
        if self.last_applied_mm is None:
            self.last_applied_mm = l_cur_mm.copy()
        return self.last_applied_mm

    def _screen(
        self, source: str, l_ref_mm: object, shape: tuple[int, ...], active: bool
    ) -> tuple[Refusal | None, np.ndarray | None]:
        if not active:
            return Refusal.INACTIVE, None
        if source != self.authority.holder:
            return Refusal.NOT_AUTHORITY, None
        try:
            arr = np.asarray(l_ref_mm, dtype=float)
        except (TypeError, ValueError):
            return Refusal.WRONG_SHAPE, None
        if arr.shape != shape:
            return Refusal.WRONG_SHAPE, None
        if not np.all(np.isfinite(arr)):
            return Refusal.NOT_FINITE, None
        return None, arr

    def _fresh(self, source: str, answers: int, latest: int) -> Refusal | None:
        """A command for a frame not yet published, too old, or already answered is refused:
        a restarted gateway must not act on commands meant for its predecessor's frames, nor a
        queued or replayed command move the robot after its moment."""
        if answers > latest:
            return Refusal.UNKNOWN_FRAME
        if (latest - answers) * self.period_s > self.watchdog.timeout_s + 1e-9:
            return Refusal.STALE
        if answers <= self.answered.get(source, -1):
            return Refusal.REPLAYED
        return None

    def release_lost(self, source: str, t_s: float) -> bool:
        """The holder ``source`` left the bus: authority goes back to the default holder (a
        verifier killed mid-test must not keep the controller out); True if it was held."""
        if self.authority.holder != source or source == self.authority.default:
            return False
        self.authority.holder = self.authority.default
        self.holders_lost += 1
        self.watchdog.feed(t_s)  # the default holder answers from its next frame
        log.warning("authority holder %s left the bus: back to %s", source, self.authority.holder)
        return True

    def status(self) -> dict[str, object]:
        return {
            "authority": self.authority.holder,
            "applied": self.applied,
            "applied_by": dict(self.applied_by),
            "refusals": dict(self.refusals),
            "clips": dict(self.clips),
            "watchdog_holding": self.watchdog.holding,
            "watchdog_trips": self.watchdog.trips,
            "holders_lost": self.holders_lost,
        }
