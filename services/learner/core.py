"""The learner's core: online learning from sensor frames, and what pauses or resets it.

It owns the one model every other service follows; ``on_frame`` and ``on_anomaly`` answer the
model when an update changed it (the shell then publishes it, so versions only grow), and the
sample store when that changed (``LearnerSamples``: the model-store keeps it, and a restarted
learner takes it back instead of starting with none). A sample the rule
picks waits for the detector's report on its frame: stored once that report is clean, dropped if
it flags (check, then learn, as in the paper; a broken robot's frames must not reach the model
before the detector has looked at them). A clean report whose d_j of an intact muscle is over
``gate_frac`` · C (the detector's gate, beyond the paper) drops the sample of its own frame too:
the detector keeps such a sample out of its anomaly model, and a model that learned it would move
towards the broken robot while d_j is still under C (a cut muscle whose d_j stops at 20–30 could
then fall back and never be flagged). An anomaly pauses learning; a new rupture state resumes
it, switching to L'_online with the new r, and a new (a) or (b), or a muscle repaired, first
drops every accumulated sample (they describe a robot that no longer exists).

``verify`` False is the paper's system without verification: nothing acts on an alarm, so no
report pauses learning or drops a sample, suspect (the guard's low tension) or over the gate; a
sample still waits for its frame's report, and the cut muscle's frames are learned with r all
ones, as the unverified robot learned them.
"""

from __future__ import annotations

import logging
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from bus.core import ServiceCore
from bus.model_codec import decode_model, encode_model
from rmae.detector import over_gate
from rmae.model import RmaeModel
from rmae.online import OnlineLearner
from rmae.params import DetectParams, InitParams, OnlineParams
from robot.geometry import GeometricModel
from robot.guard import RuptureGuard
from robot.rupture import robot_changed
from schemas._base import BusMessage
from schemas.messages import (
    AnomalyReport,
    JointTarget,
    LearnerSamples,
    ModelUpdate,
    Reply,
    RuptureState,
    SensorFrame,
)
from schemas.robot import RobotSpec

log = logging.getLogger("services.learner")


Origin = Literal["initial", "online", "restored"]


@dataclass
class LearnerCore(ServiceCore):
    spec: RobotSpec
    params: OnlineParams = field(default_factory=OnlineParams)
    verify_timeout_s: float = 15.0
    learner: OnlineLearner | None = None
    paused_at_s: float | None = None
    counts: Counter[str] = field(default_factory=Counter)
    last_loss: float | None = None
    # (t_ns, learning allowed) of recent targets: targets marked "evaluation" hold learning off,
    # as the paper's evaluation runs do
    target_modes: list[tuple[int, bool]] = field(default_factory=list)
    # how long [s] a sample waits for the detector's report on its frame before it is stored
    # unchecked (no detector running, or one far behind); 0 stores it at once
    check_wait_s: float = 5.0
    clock: Callable[[], float] = time.monotonic
    # samples waiting for their report: frame seq, since (clock), row, frame t_ns
    pending: list[tuple[int, float, np.ndarray, int]] = field(default_factory=list)
    # (frame t_ns, rupture-state version) of the latest stored samples: what was learned when
    stored: deque[tuple[int, int | None]] = field(default_factory=lambda: deque(maxlen=64))
    # a sample whose own frame's report has an intact muscle's d_j over gate_frac · threshold is
    # dropped (the detector's DetectParams.gate_frac); None learns every clean sample
    gate_frac: float | None = DetectParams().gate_frac
    over_gate: deque[int] = field(default_factory=lambda: deque(maxlen=256))  # recent such frames
    checked_seq: int = -1  # the latest frame the detector reported clean
    verify: bool = True  # False: alarms and suspect frames change nothing (see the docstring)

    phase: Literal["starting", "training", "online"] = "starting"
    progress: dict[str, Any] = field(default_factory=dict)
    # the sample store changed since it was last published (``LearnerSamples``, kept by the
    # model-store); a kept store waiting for the model and the rupture state (after a restart)
    samples_dirty: bool = False
    kept_samples: LearnerSamples | None = None
    # a restarted learner publishes no store until it has taken back the kept one (or heard
    # there is none): the model-store keeps the latest store it gets, so one published before
    # (a new sample, the latched rupture state's republish) would replace the kept store
    samples_held: bool = False
    # the model-free guard's floor (robot.guard): a still frame with an intact muscle under it
    # is suspect and gives no sample, whether or not a detector report on it ever comes (a
    # detector restarting, a sample stored unchecked after check_wait_s); None: from the spec
    f_low_n: float | None = None

    def __post_init__(self) -> None:
        if self.f_low_n is None:
            self.f_low_n = RuptureGuard.for_control(self.spec.control).f_low_n

    @property
    def model(self) -> RmaeModel | None:
        return None if self.learner is None else self.learner.model

    @property
    def state(self) -> RuptureState | None:
        return self.rupture

    # --- the first model ---------------------------------------------------------------------
    def train_initial(self, params: InitParams, seed: int = 0) -> RmaeModel:
        """The initial model, trained from the geometric model (progress in ``progress``), as
        version 1, to ``install``. Slow (minutes): the shell runs it off the bus threads and
        without its lock; it touches nothing but ``phase`` and ``progress``."""
        self.phase = "training"
        t0 = time.monotonic()

        def progress(epoch: int, epochs: int, train: float, test: float) -> None:
            self.progress = {
                "epoch": epoch,
                "epochs": epochs,
                "train_loss": train,
                "test_loss": test,
                "elapsed_s": round(time.monotonic() - t0, 2),
            }

        # torch is imported only here: a learner that restarts onto a stored model never needs
        # it, and its import is most of a cold start
        from rmae.training import train_initial

        spec = self.spec
        model, report = train_initial(
            spec.name,
            spec.D,
            spec.M,
            GeometricModel(spec).sample,
            params,
            seed=seed,
            progress=progress,
            show_bar=False,
        )
        self.progress["errors"] = report.errors
        log.info("initial model trained in %.1f s: %s", time.monotonic() - t0, report.errors)
        model.version = 1
        return model

    def install(
        self, model: RmaeModel, origin: Origin, t_ns: int, version: int | None = None
    ) -> ModelUpdate:
        """Make ``model`` the current one (trained, kept by the model-store or restored) and
        answer the update to publish."""
        self.set_model(model, version)
        self.phase = "online"
        self.model_version = model.version
        return encode_model(model, t_ns, origin)

    def on_load_model(self, update: ModelUpdate) -> list[BusMessage]:
        """A restored snapshot becomes the current model under the next version: the reply,
        then the update to publish."""
        model = decode_model(update, self.spec)
        current = self.model.version if self.model is not None else 0
        published = self.install(model, "restored", update.t_ns, max(current, update.version) + 1)
        return [Reply(ok=True, detail={"model_version": published.version}), published]

    def _update(self, t_ns: int) -> ModelUpdate:
        assert self.model is not None
        self.model_version = self.model.version
        return encode_model(self.model, t_ns, "online")

    def set_model(self, model: RmaeModel, version: int | None = None) -> RmaeModel:
        """Start from ``model`` (trained, loaded or restored); ``version`` overrides its own."""
        if version is not None:
            model.version = version
        r = None if self.rupture is None else self.rupture.r
        if self.learner is None:
            self.learner = OnlineLearner(model, self.params, r=r)
        else:
            self.learner.set_model(model)
            if r is not None:
                self.learner.set_rupture(np.asarray(r, dtype=np.float32))
        self._load_kept()
        return model

    def on_anomaly(self, report: AnomalyReport) -> list[BusMessage] | ModelUpdate | None:
        """``_on_anomaly``'s update, and the sample store when that changed."""
        return self._with_samples(self._on_anomaly(report), report.t_ns)

    def _on_anomaly(self, report: AnomalyReport) -> ModelUpdate | None:
        """A flag pauses learning and drops the waiting samples; a clean report stores those up
        to its frame. Reports come in frame order, so a clean one vouches for earlier frames.
        Answers the updated model when a stored sample updated it."""
        if not self.verify:
            self.counts["reports_unacted" if report.flagged or report.suspect else "reports"] += 1
            self.checked_seq = report.answers_seq
            if self._commit(lambda seq, _since: seq <= report.answers_seq, "samples"):
                return self._update(report.t_ns)
            return None
        if not report.flagged:
            if report.suspect or self._over_gate(report):
                self._drop_own_frame(report.answers_seq)
            # assigned, not maxed: after a gateway restart the frame count starts anew
            self.checked_seq = report.answers_seq
            if self._commit(lambda seq, _since: seq <= report.answers_seq, "samples"):
                return self._update(report.t_ns)
            return None
        if self.pending:
            self.counts["samples_dropped"] += len(self.pending)
            self.pending.clear()
        if self.learner is not None and not self.learner.paused:
            self.learner.pause()
            self.paused_at_s = report.t_ns * 1e-9
            self.counts["pauses"] += 1
            log.info("anomaly on %s: online learning paused", report.flagged)
        return None

    def _over_gate(self, report: AnomalyReport) -> bool:
        """An intact muscle's d_j over the gate (a ruptured one's d is not about this robot)."""
        r = self.rupture.r if self.rupture is not None else [1] * len(report.d)
        return over_gate(report.d, r, report.threshold, self.gate_frac)

    def _drop_own_frame(self, seq: int) -> None:
        self.over_gate.append(seq)  # a report ahead of its frame's sample: dropped on arrival
        keep = [p for p in self.pending if p[0] != seq]
        self.counts["samples_gated"] += len(self.pending) - len(keep)
        self.pending = keep

    def _commit(self, ready: Callable[[int, float], bool], kind: str) -> bool:
        """Store the waiting samples ``ready`` picks, in frame order; True if one updated."""
        if not self.pending:
            return False
        keep, updated = [], False
        for seq, since, row, t_ns in self.pending:
            if ready(seq, since):
                updated |= self._store(row, kind, t_ns)
            else:
                keep.append((seq, since, row, t_ns))
        self.pending = keep
        return updated

    def _store(self, row: np.ndarray, kind: str, t_ns: int) -> bool:
        """Commit one sample row (of the frame at ``t_ns``), counted as ``kind``; True if it
        updated the model."""
        if self.learner is None:
            return False
        res = self.learner.commit(row)
        if res.taken:
            self.counts[kind] += 1
            self.stored.append((t_ns, self.rupture_version))
            self.samples_dirty = True
        if res.updated:
            self.counts["updates"] += 1
            self.last_loss = res.loss
        return res.updated

    def apply_rupture(self, old: RuptureState | None, state: RuptureState) -> None:
        changed = robot_changed(old, state)
        if self.learner is not None:
            if changed:
                self.learner.reset()
                self.pending.clear()
                self.counts["resets"] += 1
            # published again under the new version, reset or not: the model-store serves a
            # restarted learner only a store of the current rupture state
            self.samples_dirty = True
            self.learner.set_rupture(np.asarray(state.r, dtype=np.float32))
            self.learner.resume()
        self.paused_at_s = None
        self._load_kept()

    def on_target(self, target: JointTarget) -> None:
        self.target_modes.append((target.t_ns, target.source != "evaluation"))
        self.target_modes.sort()
        del self.target_modes[:-16]

    def learning_allowed(self, t_ns: int) -> bool:
        allowed = True
        for t, ok in self.target_modes:
            if t > t_ns:
                break
            allowed = ok
        return allowed

    def on_frame(self, frame: SensorFrame) -> list[BusMessage] | ModelUpdate | None:
        """Select a sample from ``frame`` and store the waiting samples that are checked (or
        waited too long); answers the updated model when that updated it, and the sample store
        when it changed (a rupture's reset included)."""
        update = self._update(frame.t_ns) if self._learn(frame) else None
        return self._with_samples(update, frame.t_ns)

    # --- the sample store, kept across restarts ------------------------------------------------
    def _with_samples(
        self, update: ModelUpdate | None, t_ns: int
    ) -> list[BusMessage] | ModelUpdate | None:
        lrn = self.learner
        if self.samples_held or not self.samples_dirty or lrn is None or self.model_version is None:
            return update
        self.samples_dirty = False
        th, f, l = lrn.samples()
        store = LearnerSamples(
            t_ns=t_ns,
            model_version=self.model_version,
            rupture_version=self.rupture_version,
            theta_rad=th.tolist(),
            tension_n=f.tolist(),
            length_mm=l.tolist(),
        )
        return [store] if update is None else [update, store]

    def hold_samples(self) -> None:
        """Publish no sample store until ``release_samples`` (a restart that will ask the
        model-store for the kept one): what is taken meanwhile joins the kept store."""
        self.samples_held = True

    def release_samples(self) -> None:
        """The kept store was asked for (answered, none kept, or no answer in time): the store
        is published again, at once if it changed; a kept store still waiting for the rupture
        state holds it until it is loaded."""
        if self.kept_samples is None:
            self.samples_held = False

    def adopt_samples(self, kept: LearnerSamples) -> bool:
        """Take the sample store the model-store kept (after a restart); loaded once the model
        and the rupture state it belongs to are here. False if it is of another robot state."""
        if self.rupture is not None and kept.rupture_version != self.rupture.version:
            self.counts["stored_samples_refused"] += 1
            self.samples_held = False
            return False
        self.kept_samples = kept
        self._load_kept()
        return True

    def _load_kept(self) -> None:
        kept, lrn = self.kept_samples, self.learner
        if kept is None or lrn is None or self.rupture is None:
            return
        self.kept_samples = None
        self.samples_held = False
        if kept.rupture_version != self.rupture.version or not kept.theta_rad:
            return  # another robot state, or nothing kept
        # samples taken since the restart (frames came before the kept store) are of the same
        # robot state: the kept ones join them, before them as the older
        n = lrn.extend_store(kept.theta_rad, kept.tension_n, kept.length_mm, older=True)
        self.samples_dirty = True
        self.counts["stored_samples_loaded"] += 1
        log.info("sample store of %d samples restored", n)

    def _learn(self, frame: SensorFrame) -> bool:
        lrn = self.learner
        if lrn is None or frame.theta_rad is None:
            return False
        if not self.learning_allowed(frame.t_ns):
            self.counts["evaluation_frames"] += 1
            return False
        t_s = frame.t_ns * 1e-9
        if (
            lrn.paused
            and self.paused_at_s is not None
            and t_s - self.paused_at_s > self.verify_timeout_s
        ):
            log.warning("no verdict %.1f s after the anomaly: resuming", self.verify_timeout_s)
            lrn.resume()
            self.paused_at_s = None
            self.counts["verify_timeouts"] += 1
        row = lrn.select(frame.theta_rad, frame.tension_n, frame.length_mm)
        if row is not None and self.verify and self._suspect(frame):
            self.counts["samples_suspect"] += 1
            row = None
        if row is not None and self.check_wait_s <= 0:
            return self._store(row, "samples_unchecked", frame.t_ns)
        if row is not None and frame.seq in self.over_gate:
            self.counts["samples_gated"] += 1
            row = None
        if row is not None:
            self.pending.append((frame.seq, self.clock(), row, frame.t_ns))
        if not self.pending:
            return False
        now = self.clock()
        checked = self.checked_seq
        updated = self._commit(lambda seq, _since: seq <= checked, "samples")
        stale = now - self.check_wait_s
        if any(p[1] < stale for p in self.pending):
            if not self.counts["samples_unchecked"]:
                log.warning(
                    "no anomaly report %.1f s after a sample: stored unchecked", self.check_wait_s
                )
            updated |= self._commit(lambda _seq, since: since < stale, "samples_unchecked")
        return updated

    def _suspect(self, frame: SensorFrame) -> bool:
        """An intact muscle under the guard's floor in ``frame``."""
        assert self.f_low_n is not None
        r = self.rupture.r if self.rupture is not None else [1] * len(frame.tension_n)
        return any(rj and f < self.f_low_n for f, rj in zip(frame.tension_n, r, strict=True))

    def detail(self) -> dict[str, Any]:
        lrn = self.learner
        return {
            "phase": self.phase,
            "progress": self.progress,
            "paused": bool(lrn is not None and lrn.paused),
            "n_samples": 0 if lrn is None else lrn.n_samples,
            "samples_waiting": len(self.pending),
            "samples_held": self.samples_held,
            "stored_recent": [list(x) for x in self.stored],
            "anchor": self.params.anchor_kind,
            "rupture_aware": bool(lrn is not None and not lrn.r.all()),
            "last_loss": self.last_loss,
            "verify": self.verify,
            **dict(self.counts),
        }
