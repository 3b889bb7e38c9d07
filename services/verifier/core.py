"""The verifier's core: from an anomaly to a new rupture state, one sensor frame at a time.

It turns the rupture protocol into messages for its shell to send: ``AuthorityRequest``s to take
authority at the gateway and hand it back, the pull test's ``LengthCommand``s (the other muscles
keep the command they had), a ``SetOffsetRequest`` to re-initialise a length origin for (b), and
the new latched ``RuptureState``. The gateway's replies come back through ``on_authority_reply``
and ``on_offset_reply``. The pull test itself and the L_verify re-initialisation are
rmae.verifier's.

An interrupted pull (beyond the paper): the test reads the muscle's answer to its own commands,
so frames that stop coming (a router restart) or come from a gateway that started anew (a
gateway restart, whose twin never got those commands) would read as a muscle that does not
answer, a false (a). A frame of another gateway run, or a seq gap over ``MAX_FRAME_GAP``, ends
the verification with no verdict and hands authority back (``interrupted``); the alarm, if it
is real, starts a new one.

A persisting alarm (beyond the paper): one corrupted muscle drags the reconstruction of its
synergists along, so the detector may flag a working muscle first. The pull test then finds it
working, (c); the alarm comes back on the
next frame, on the same muscle. Testing it again would loop until the detector absorbs the broken
robot into its anomaly model and falls silent. Instead, an alarm that names only muscles found
working within ``recheck_s`` is put on the most anomalous intact muscle not yet cleared, if its
d_j is over ``VerifyParams.escalate_frac`` · C (half of it): a muscle far under C has no anomaly
of its own to explain, and a pull on it for a borderline alarm can read a false (b)
(docs/system.md); a broken one far under C is the guard's, whose tension collapsed. With none
over it the alarm is left (``escalations_refused``) until the cleared muscle's ``recheck_s``
has passed.

Backups (beyond the paper, which tests every muscle with d_j > C): the detector's isolation flags
the one muscle whose exclusion best explains the frame, but the others near C (over
``VerifyParams.backup_ratio`` · C, the service's ``backup_ratio`` setting) are muscles with an
anomaly too. They are queued after the flagged ones as backups, most anomalous first, and tested
only while no break has been found: once a muscle reads (a) or (b) it explains the alarm, and a
working synergist dragged along is not pulled. If the flagged muscle is a working synergist, its
(c) is followed straight away by the test of the broken one instead of waiting for an alarm that
may not come again (docs/system.md has the d_j of both cases on elbow1).

A command far from the route (beyond the paper): a faulty or hostile controller may command a
wire far out (the twin's motors pay out to their stop, ~80 mm of slack on elbow1) or far in
(every wire at the gateway's tension clip). From a slack wire a pull of Δl_pull shows no
tension, a false (a); a wire at the clip cannot rise, (a) again; and judged against such a
command a taut wire reads (b). Where the command held lies more than Δl_max from the
straight-line taut length at the frame's posture (robot.geometry at f_bias; a working controller
commands within the elastic stretch of the true length, which the straight lines miss by up to
~70 mm where routes wrap), the test holds that muscle at its taut length instead, and the
tested one is pulled up to Δl_max past it (``PullTest(taut_mm=...)``): an attached wire's
tension rises on the way, (c); a cut wire shows none, (a). No (b) is read from such a test: the
command before it gives nothing to measure an offset against.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from bus.core import ServiceCore
from rmae.model import RmaeModel
from rmae.params import VerifyParams
from rmae.verifier import PullTest, Verdict, reinit_length, verification_order
from robot.geometry import GeometricModel
from schemas._base import BusMessage
from schemas.messages import (
    AnomalyReport,
    AuthorityRequest,
    LengthCommand,
    MaintenanceRequest,
    Reply,
    ReplyCode,
    RestoreRequest,
    RuptureState,
    SensorFrame,
    SetOffsetRequest,
)
from schemas.robot import RobotSpec

log = logging.getLogger("services.verifier")


Step = AuthorityRequest | SetOffsetRequest | RuptureState | LengthCommand
TAKE = AuthorityRequest(source="verifier", take=True)
RELEASE = AuthorityRequest(source="verifier", take=False)


def step_kind(msg: BusMessage) -> str:
    """What a step of the protocol is: take, release, offset, publish or command."""
    if isinstance(msg, AuthorityRequest):
        return "take" if msg.take else "release"
    if isinstance(msg, SetOffsetRequest):
        return "offset"
    if isinstance(msg, RuptureState):
        return "publish"
    return "command"


MAX_FRAME_GAP = 25  # frames missed in a row (0.25 s at 100 Hz) that end a pull test


@dataclass
class VerifierCore(ServiceCore):
    spec: RobotSpec
    params: VerifyParams
    state: RuptureState
    model: RmaeModel | None = None
    last_l_ref_mm: np.ndarray | None = None
    queue: list[int] = field(default_factory=list)  # muscle numbers still to test
    backups: set[int] = field(default_factory=set)  # queued only as near C (backup_ratio)
    test: PullTest | None = None
    hold_mm: np.ndarray | None = None
    phase: Literal["idle", "acquiring", "testing", "releasing"] = "idle"
    verdicts: dict[int, str] = field(default_factory=dict)
    offsets: dict[int, float] = field(default_factory=dict)
    reason: str = ""
    # muscle number → plant time [s] of its last (c): the alarm that follows is not its own
    cleared: dict[int, float] = field(default_factory=dict)
    recheck_s: float = 1.0
    # maintenance: a muscle module is being repaired; alarms are counted, not verified
    hold_reason: str | None = None
    seq_out: int = 0
    counts: Counter[str] = field(default_factory=Counter)
    events: list[dict[str, Any]] = field(default_factory=list)  # the protocol's steps, recent
    t_ns: int = 0  # plant time of the latest frame (or, while none are followed, report)
    feed: tuple[int, int] | None = None  # (epoch_ns, seq) of the last frame of this pull
    pending: RuptureState | None = None  # the verdict, published once the release confirms it
    geometry: GeometricModel | None = None  # taut lengths, for commands far from the route
    taut_mm: np.ndarray | None = None  # this pull's taut holds of such muscles (NaN: others)

    def __post_init__(self) -> None:
        if self.geometry is None:
            self.geometry = GeometricModel(self.spec)

    @classmethod
    def for_spec(cls, spec: RobotSpec, **overrides: object) -> VerifierCore:
        """The core for ``spec``'s thresholds; ``overrides`` are further VerifyParams fields."""
        params = VerifyParams.from_control(spec.control, **overrides)
        return cls(spec, params, RuptureState.all_intact(spec))

    @property
    def busy(self) -> bool:
        return self.phase != "idle"

    @property
    def rupture_version(self) -> int | None:
        return self.state.version  # the verifier writes the rupture state: its own is current

    def apply_model(self, model: RmaeModel) -> None:
        self.model = model

    def event(self, event: str, **detail: Any) -> None:
        """A step of the protocol, kept for the status (plant time of the latest frame)."""
        self.events.append({"t_ns": self.t_ns, "event": event, "detail": detail})
        del self.events[:-50]

    # --- inputs ------------------------------------------------------------------------------
    def adopt(self, state: RuptureState) -> bool:
        """Adopt a newer state kept by the model-store (after a restart)."""
        if state.version <= self.state.version or self.busy:
            return False
        self.state = state
        return True

    def on_command(self, cmd: LengthCommand) -> None:
        if cmd.source == "controller":
            self.last_l_ref_mm = np.asarray(cmd.l_ref_mm, dtype=float)

    def on_anomaly(self, report: AnomalyReport, t_s: float | None = None) -> list[Step]:
        t_s = report.t_ns * 1e-9 if t_s is None else t_s
        if not report.flagged or self.busy:
            return []
        if self.hold_reason is not None:
            self.counts["alarms_held"] += 1
            return []
        recent = {n for n, t in self.cleared.items() if 0.0 <= t_s - t <= self.recheck_s}
        idx = self.spec.muscle_index

        def num(j: int) -> int:
            return self.spec.muscles[j].number

        todo, backups = verification_order(
            report.d,
            [idx(n) for n in report.flagged],
            self.state.r,
            report.threshold,
            {idx(n) for n in recent},
            self.params.backup_ratio,
            self.params.escalate_frac,
        )
        flagged = [n for n in report.flagged if self.state.r[idx(n)] == 1]
        if not todo:
            if flagged and set(flagged) <= recent:
                self.counts["escalations_refused"] += 1  # reports: nothing near C to move on to
            return []  # nothing intact flagged, or nothing left to explain it
        if set(flagged) <= recent:
            self.counts["escalations"] += 1
            nxt = num(todo[0])
            return self.start([nxt], f"anomaly on {flagged} persists after (c): #{nxt}")
        muscles = [num(j) for j in todo]
        return self.start(muscles, f"anomaly on {muscles}", backups=[num(j) for j in backups])

    def start(
        self, muscles: list[int], reason: str, backups: tuple[int, ...] | list[int] = ()
    ) -> list[Step]:
        if self.busy:
            return []
        self.queue, self.verdicts, self.offsets, self.reason = list(muscles), {}, {}, reason
        self.queue += [n for n in backups if n not in self.queue]
        self.backups = set(backups)
        self.phase, self.feed = "acquiring", None
        self.counts["verifications"] += 1
        log.info("verifying muscles %s (%s)", muscles, reason)
        return [TAKE]

    def on_authority_reply(self, req: AuthorityRequest, reply: Reply) -> list[Step]:
        """A take starts the test; the release that ends one confirms its verdict: the new
        state is published only if the verifier still held authority, i.e. every command of
        the pull reached the robot."""
        if req.take:
            self.authority_granted(reply.ok)
        self.event(
            "authority_taken" if req.take else "authority_released",
            ok=reply.ok,
            holder=reply.detail.get("holder"),
        )
        if req.take or self.pending is None:
            return []
        pending, self.pending = self.pending, None
        self.phase = "idle"
        if not reply.ok:
            # authority went back to the controller during the pull (the router or the
            # gateway restarted, the verifier left the bus for a moment): its commands were
            # refused, so what it read is not the muscle's answer to them
            # (released once more: a release whose reply was lost must not leave the
            # gateway with a holder that has stopped commanding)
            return self._interrupt(f"authority lost during the pull ({reply.error or 'refused'})")
        self.state = pending
        return [pending]

    def on_offset_reply(self, req: SetOffsetRequest, reply: Reply) -> None:
        self.event("offset_reinitialised", muscle=req.muscle, l_mm=round(req.l_mm, 2), ok=reply.ok)
        if not reply.ok:
            log.error("offset re-initialisation of #%d refused: %s", req.muscle, reply.error)

    def authority_granted(self, granted: bool) -> None:
        if self.phase != "acquiring":
            return
        if granted:
            self.phase = "testing"
        else:
            log.warning("the gateway refused authority; verification abandoned")
            self.counts["authority_refused"] += 1
            self.phase, self.queue = "idle", []

    def abandon(self, why: str) -> bool:
        """Give up a verification before authority was asked for (no fresh sensor frame came):
        nothing was tested and the rupture state stays as it is. Counted as ``abandoned``."""
        if self.phase != "acquiring":
            return False
        log.warning("verification of %s abandoned: %s", self.queue, why)
        self.counts["abandoned"] += 1
        self.phase, self.queue, self.backups = "idle", [], set()
        return True

    # --- per frame ---------------------------------------------------------------------------
    def on_frame(self, frame: SensorFrame) -> list[Step]:
        """The pull test's command for this frame, after any conclusion it reached."""
        self.t_ns = frame.t_ns
        if self.phase != "testing":
            return []
        why = self._feed_broken(frame)
        if why is not None:
            return self._interrupt(why)
        f = np.asarray(frame.tension_n, dtype=float)
        l = np.asarray(frame.length_mm, dtype=float)
        if self.hold_mm is None:
            self.hold_mm = l.copy() if self.last_l_ref_mm is None else self.last_l_ref_mm.copy()
            self._hold_far_commands(frame, l)
        if self.test is None:
            number = self.queue[0]
            i = self.spec.muscle_index(number)
            far = self.taut_mm is not None and not np.isnan(self.taut_mm[i])
            taut = float(self.taut_mm[i]) if far else None  # type: ignore[index]
            self.test = PullTest(i, float(self.hold_mm[i]), self.params, taut_mm=taut)
        step = self.test.step(f, l)
        concluded = [] if step.verdict is None else self._conclude(step.verdict, frame)
        out: list[Step] = []
        if self.phase == "testing":
            l_ref = self.hold_mm.copy()
            if self.test is not None and step.l_ref_mm is not None and step.verdict is None:
                l_ref[self.test.i] = step.l_ref_mm
            self.seq_out += 1
            out.append(
                LengthCommand(
                    seq=self.seq_out,
                    answers_seq=frame.seq,
                    t_ns=frame.t_ns,
                    l_ref_mm=[float(x) for x in l_ref],
                    source="verifier",
                )
            )
        return out + concluded

    def _hold_far_commands(self, frame: SensorFrame, l: np.ndarray) -> None:
        """Hold every intact muscle commanded far from its route at its taut length (see the
        module docstring)."""
        self.taut_mm = None
        if frame.theta_rad is None or self.geometry is None:
            return
        assert self.hold_mm is not None
        theta = np.asarray(frame.theta_rad, dtype=float)[None]
        f_bias = np.full((1, self.spec.M), self.spec.control.f_bias_n)
        taut = self.geometry.lengths_mm(theta, f_bias)[0]
        intact = np.asarray(self.state.r) == 1
        far = intact & (np.abs(self.hold_mm - taut) > self.params.dl_max_mm)
        if not far.any():
            return
        numbers = [self.spec.muscles[j].number for j in np.flatnonzero(far)]
        log.warning(
            "muscles %s commanded far from their routes (command %s mm, reading %s mm, taut "
            "%s mm): held taut for the pull",
            numbers,
            np.round(self.hold_mm[far], 1).tolist(),
            np.round(l[far], 1).tolist(),
            np.round(taut[far], 1).tolist(),
        )
        self.counts["far_commands_held"] += len(numbers)
        self.event("far_commands_held", muscles=numbers)
        self.hold_mm[far] = taut[far]
        self.taut_mm = np.where(far, taut, np.nan)

    def _feed_broken(self, frame: SensorFrame) -> str | None:
        """Why the frames no longer answer this pull's commands, if they do not."""
        last, self.feed = self.feed, (frame.epoch_ns, frame.seq)
        if last is None:
            return None
        if frame.epoch_ns != last[0]:
            return "the gateway started anew during the pull"
        if frame.seq - last[1] > MAX_FRAME_GAP:
            return f"{frame.seq - last[1] - 1} frames missed during the pull"
        return None

    def _interrupt(self, why: str) -> list[Step]:
        """End the verification without a verdict: the rupture state stays as it was."""
        log.warning("verification of %s interrupted: %s", self.queue, why)
        self.counts["interrupted"] += 1
        self.event("verification_interrupted", why=why, muscles=list(self.queue))
        self.phase, self.queue, self.backups = "idle", [], set()
        self.test, self.hold_mm, self.feed, self.verdicts = None, None, None, {}
        self.taut_mm = None
        return [RELEASE]

    def _conclude(self, verdict: Verdict, frame: SensorFrame) -> list[Step]:
        assert self.test is not None
        number = self.queue.pop(0)
        i = self.test.i
        self.verdicts[number] = verdict.value
        self.counts[f"verdict_{verdict.value}"] += 1
        if verdict is Verdict.FALSE_ALARM:
            self.cleared[number] = frame.t_ns * 1e-9
        else:
            self.cleared.pop(number, None)
        log.info(
            "muscle #%d: verdict (%s), pulled after %d frames of winding in",
            number,
            verdict.value,
            self.test.wait_frames,
        )
        actions: list[Step] = []
        if verdict is Verdict.OFFSET:
            l_est = self._reinit(i, frame)
            self.offsets[number] = l_est - float(frame.length_mm[i])  # the correction applied
            actions.append(SetOffsetRequest(muscle=number, l_mm=l_est))
            assert self.hold_mm is not None
            self.hold_mm[i] = l_est  # hold the muscle where its new origin says it is
        self.test = None
        if verdict is not Verdict.FALSE_ALARM:
            # a break explains the alarm: the backups were dragged along by it
            self.queue = [n for n in self.queue if n not in self.backups]
        if not self.queue:
            if not any(self._next_r()):
                return actions + self._refuse_all_ruptured()
            # released first: the state goes out when the gateway confirms the verifier held
            # authority to the end (on_authority_reply)
            self.pending = self._next_state(frame.t_ns)
            actions.append(RELEASE)
            self.phase, self.hold_mm, self.taut_mm = "releasing", None, None
        return actions

    def _refuse_all_ruptured(self) -> list[Step]:
        """Every muscle would read (a): no such state is published (RMAE has no muscle left to
        drive the robot by, and no service can take it). More likely than every wire cut at
        once is a cause the pull cannot tell from a cut, such as every wire paid out by a
        command far beyond its route; the robot is held for maintenance (``rmae repair`` or a
        maintenance end lifts it)."""
        verdicts = ", ".join(f"#{n}={v}" for n, v in self.verdicts.items())
        why = f"every muscle reads ruptured ({verdicts}): no rupture state published"
        log.error("%s; alarms are held until maintenance ends", why)
        self.counts["all_ruptured_refused"] += 1
        self.event("all_ruptured_refused", verdicts=dict(self.verdicts))
        out = self._interrupt(why)
        self.hold_reason = why
        return out

    def _next_r(self) -> list[int]:
        return [0 if s == "a" else 1 for s in self._next_states()]

    def _next_states(self) -> list[Any]:
        """Each muscle's state after the verdicts (a false alarm does not undo an earlier (b))."""
        states: list[Any] = list(self.state.states)
        for number, v in self.verdicts.items():
            i = self.spec.muscle_index(number)
            if v != "c" or states[i] == "intact":
                states[i] = v
        return states

    def _reinit(self, i: int, frame: SensorFrame) -> float:
        if self.model is None or frame.theta_rad is None:
            # without a model (or a measured θ) keep the reading: better than a guess
            return float(frame.length_mm[i])
        l_est = reinit_length(
            self.model,
            i,
            np.asarray(frame.theta_rad),
            np.asarray(frame.tension_n),
            np.asarray(frame.length_mm),
            self.params,
        )
        return float(l_est[i])

    def on_maintenance(self, req: MaintenanceRequest) -> Reply:
        if not self.hold(req.hold, req.reason):
            return Reply.fail(ReplyCode.BUSY, "a verification is running")
        self.event("maintenance_started" if req.hold else "maintenance_ended", reason=req.reason)
        log.info("maintenance %s (%s)", "on" if req.hold else "off", req.reason)
        return Reply(ok=True, detail={"holding": req.hold})

    def on_repaired(self, req: RestoreRequest) -> list[BusMessage]:
        """The repaired muscles intact again: the reply, then the new state to publish."""
        state = self.repaired(list(req.repaired_muscles), self.t_ns)
        if state is None:
            return [Reply.fail(ReplyCode.BUSY, "a verification is running")]
        return [Reply(ok=True, detail={"rupture_version": state.version}), state]

    def forget_command(self) -> None:
        """A verification starts from the controller's next command, not an old one."""
        self.last_l_ref_mm = None

    def idle(self) -> bool:
        return not self.busy

    def detail(self) -> dict[str, Any]:
        return {
            "phase": self.phase,
            "maintenance": self.hold_reason,
            "events": list(self.events),
            "verdicts": {str(k): v for k, v in self.verdicts.items()},
            "states": list(self.state.states),
            **dict(self.counts),
        }

    def hold(self, on: bool, reason: str = "") -> bool:
        """Start (or end) maintenance; refused while a verification runs."""
        if on and self.busy:
            return False
        self.hold_reason = (reason or "maintenance") if on else None
        return True

    def repaired(self, muscles: list[int], t_ns: int) -> RuptureState | None:
        """The muscles listed are intact again (after repair or replacement): a new version.

        It ends maintenance: the robot is whole again and alarms mean something again.
        """
        if self.busy:
            return None
        self.hold_reason = None
        states: list[Any] = list(self.state.states)
        offsets = list(self.state.offsets_mm)
        for number in muscles:
            i = self.spec.muscle_index(number)
            states[i], offsets[i] = "intact", 0.0
        self.state = RuptureState(
            version=self.state.version + 1,
            t_ns=t_ns,
            r=[0 if s == "a" else 1 for s in states],
            states=states,
            offsets_mm=offsets,
            reason=f"repaired {muscles}",
        )
        return self.state

    def _next_state(self, t_ns: int) -> RuptureState:
        """The state the verdicts give, from the current one (not yet adopted)."""
        states = self._next_states()
        offsets = list(self.state.offsets_mm)
        for number in self.verdicts:
            if number in self.offsets:
                offsets[self.spec.muscle_index(number)] = self.offsets[number]
        r = [0 if s == "a" else 1 for s in states]
        return RuptureState(
            version=self.state.version + 1,
            t_ns=t_ns,
            r=r,
            states=states,
            offsets_mm=offsets,
            reason=f"{self.reason}: " + ", ".join(f"#{n}={v}" for n, v in self.verdicts.items()),
        )
