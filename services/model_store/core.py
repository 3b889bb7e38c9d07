"""The model-store's core: what it keeps and answers, on disk through ``ModelStore``.

It follows the latched model (the latest is written atomically with a checksum), the latched
rupture state (kept too, so that a restarted verifier resumes from it), the detector's window and
the learner's sample store (so that either, restarted, carries on where it was); a new (a) or (b)
snapshots the model with the reason and r. It answers the learner's ask for the latest model,
the verifier's for the kept rupture state, snapshot and list requests, and turns a restore into
the two calls that carry it out (the learner loads the snapshot; the verifier marks the
repaired muscles intact).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from bus.core import ServiceCore
from rmae.files import atomic_write
from robot.rupture import new_breaks, robot_changed
from schemas._base import BusMessage
from schemas.codec import BusDecodeError, decode, encode
from schemas.messages import (
    DetectorState,
    LearnerSamples,
    ModelUpdate,
    Reply,
    ReplyCode,
    RestoreRequest,
    RuptureState,
    SnapshotInfo,
    SnapshotList,
    SnapshotRequest,
)
from services.model_store.store import (
    DISK_FULL,
    ModelStore,
    SnapshotNotFoundError,
    StoreCorruptError,
    StoreFullError,
)

log = logging.getLogger("services.model_store")
M = TypeVar("M", bound=BusMessage)
NO_MODEL = "no model in the store"


@dataclass
class ModelStoreCore(ServiceCore):
    store: ModelStore
    latest: ModelUpdate | None = None
    window: DetectorState | None = None  # the detector's anomaly-model window
    samples: LearnerSamples | None = None  # the learner's sample store
    snapshots_taken: int = 0
    corrupt: int = 0
    disk_full: int = 0  # writes refused by a full disk (each logged with what was not written)
    last_write_error: str | None = None

    @classmethod
    def open(cls, store: ModelStore) -> ModelStoreCore:
        """The core over what ``store`` kept: its latest model and rupture state, if sound."""
        core = cls(store)
        store.sweep()  # what a crash left is set aside before anything is read
        try:
            core.latest = store.latest()
        except StoreCorruptError as exc:
            core.corrupt += 1
            log.error("stored latest model refused: %s", exc)
        core.rupture = core._load(core._state_path, RuptureState)
        core.window = core._load(core._window_path, DetectorState)
        core.samples = core._load(core._samples_path, LearnerSamples)
        if core.latest is not None:
            core.model_version = core.latest.version
        return core

    @property
    def state(self) -> RuptureState | None:
        return self.rupture

    @property
    def _state_path(self) -> Path:
        return self.store.dir / "rupture.msgpack"

    @property
    def _window_path(self) -> Path:
        return self.store.dir / "detector.msgpack"

    @property
    def _samples_path(self) -> Path:
        return self.store.dir / "samples.msgpack"

    def _load(self, path: Path, cls: type[M]) -> M | None:
        if not path.exists():
            return None
        try:
            return decode(path.read_bytes(), cls, key=str(path))
        except BusDecodeError as exc:
            self.corrupt += 1
            log.error("stored %s refused: %s", cls.SCHEMA, exc)
            return None

    def on_window(self, state: DetectorState) -> None:
        """The detector's latest window, kept on disk for a detector that restarts."""
        if self.window is not None and state == self.window:
            return
        if self.window is not None and state.model_version < self.window.model_version:
            self.ignored["stale_window"] += 1  # a replayed window must not replace the kept one
            return
        self.window = state
        self._persist("detector window", lambda: atomic_write(self._window_path, encode(state)))

    def on_samples(self, state: LearnerSamples) -> None:
        """The learner's latest sample store, kept on disk for a learner that restarts."""
        kept = self.samples
        if kept is not None and state == kept:
            return
        # an older model's store is a replay and must not replace the kept one; plant time is
        # no guide (a restarted sim gateway starts it again from 0)
        if kept is not None and state.model_version < kept.model_version:
            self.ignored["stale_samples"] += 1
            return
        self.samples = state
        self._persist("learner samples", lambda: atomic_write(self._samples_path, encode(state)))

    def on_kept_samples(self, _req: object) -> LearnerSamples | Reply:
        kept = self.samples
        if kept is None or (
            self.rupture is not None and kept.rupture_version != self.rupture.version
        ):
            return Reply.fail(ReplyCode.NOT_FOUND, "no learner samples for this rupture state")
        return kept

    def _persist(self, what: str, write: Any) -> bool:
        """Run one write; a full disk is logged, counted and survived (the value stays served
        from memory, what was stored before stays on disk)."""
        try:
            write()
            return True
        except OSError as exc:
            if not isinstance(exc, StoreFullError) and exc.errno not in DISK_FULL:
                raise
            self.disk_full += 1
            self.last_write_error = f"{what}: {exc}"
            log.error("%s not stored: %s", what, exc)
            return False

    def on_kept_window(self, _req: object) -> DetectorState | Reply:
        w = self.window
        if w is None or (self.rupture is not None and w.rupture_version != self.rupture.version):
            return Reply.fail(ReplyCode.NOT_FOUND, "no detector window for this rupture state")
        return w

    # --- followed ------------------------------------------------------------------------------
    def apply_model(self, update: ModelUpdate) -> None:
        self.latest = update
        self._persist(f"model v{update.version}", lambda: self.store.save_latest(update))

    def apply_rupture(self, old: RuptureState | None, state: RuptureState) -> None:
        self._persist(
            f"rupture state v{state.version}",
            lambda: atomic_write(self._state_path, encode(state)),
        )
        if new_breaks(old, state) and self.latest is not None:
            self._snapshot(self.latest, state)
        if old is not None and not robot_changed(old, state):
            self._carry_over(old, state)

    def _carry_over(self, old: RuptureState, state: RuptureState) -> None:
        """A new rupture state that changed nothing (a (c) verdict): the kept sample store and
        window still describe this robot and are served under the new version. Their owner
        republishes them too, but one that was down meanwhile (killed during the verification)
        would otherwise be refused its own data on restart."""
        if self.samples is not None and self.samples.rupture_version == old.version:
            self.samples = self.samples.model_copy(update={"rupture_version": state.version})
            kept = self.samples
            self._persist("learner samples", lambda: atomic_write(self._samples_path, encode(kept)))
        if self.window is not None and self.window.rupture_version == old.version:
            self.window = self.window.model_copy(update={"rupture_version": state.version})
            win = self.window
            self._persist("detector window", lambda: atomic_write(self._window_path, encode(win)))

    def _snapshot(self, latest: ModelUpdate, state: RuptureState) -> None:
        try:
            info = self.store.snapshot(latest, state.reason or "rupture", list(state.r), state.t_ns)
        except StoreFullError as exc:
            self.disk_full += 1
            self.last_write_error = f"snapshot of model v{latest.version}: {exc}"
            log.error("snapshot of model v%d not stored: %s", latest.version, exc)
            return
        self.snapshots_taken += 1
        log.info("snapshot %s of model v%d (%s)", info.snapshot_id, info.model_version, info.reason)

    # --- answered ------------------------------------------------------------------------------
    def on_latest(self, _req: object) -> ModelUpdate | Reply:
        return self.latest or Reply.fail(ReplyCode.NOT_FOUND, NO_MODEL)

    def on_kept_rupture(self, _req: object) -> RuptureState | Reply:
        return self.rupture or Reply.fail(ReplyCode.NOT_FOUND, "no rupture state in the store")

    def on_list(self, _req: object) -> SnapshotList:
        return SnapshotList(snapshots=self.store.list())

    def on_snapshot(self, req: SnapshotRequest) -> SnapshotInfo | Reply:
        if self.latest is None:
            return Reply.fail(ReplyCode.NOT_FOUND, NO_MODEL)
        r = list(self.rupture.r) if self.rupture is not None else list(self.latest.r)
        try:
            info = self.store.snapshot(self.latest, req.reason, r, self.latest.t_ns)
        except StoreFullError as exc:
            self.disk_full += 1
            self.last_write_error = f"snapshot: {exc}"
            return Reply.fail(ReplyCode.FAILED, str(exc))
        self.snapshots_taken += 1
        return info

    def restore_plan(self, req: RestoreRequest) -> tuple[SnapshotInfo, ModelUpdate] | Reply:
        """The snapshot a restore brings back, or why not."""
        try:
            return self.store.load_snapshot(req.snapshot_id)
        except (SnapshotNotFoundError, StoreCorruptError) as exc:
            code = (
                ReplyCode.NOT_FOUND if isinstance(exc, SnapshotNotFoundError) else ReplyCode.FAILED
            )
            return Reply.fail(code, str(exc))

    def detail(self) -> dict[str, Any]:
        return {
            "stored_model_version": None if self.latest is None else self.latest.version,
            "snapshots": len(self.store.list()),
            "snapshots_taken": self.snapshots_taken,
            "corrupt_refused": self.corrupt,
            "set_aside": list(self.store.set_aside),
            "disk_full": self.disk_full,
            "last_write_error": self.last_write_error,
            "root": str(self.store.dir),
            **self.ignored,
        }
