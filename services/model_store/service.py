"""The model-store process: keeps every model the learner publishes, snapshots on (a)/(b).

Follows the latched ``model`` key (the latest is written to disk atomically with a checksum) and
the latched ``rupture`` key (kept too, so a restarted verifier resumes from it; a new (a) or (b)
snapshots the model with the reason and r). Requests under ``svc/model_store/``: ``latest`` (the
model for a learner starting without one), ``rupture``, ``snapshot``, ``list``, ``restore``.
"""

from __future__ import annotations

import json
import logging
import threading
from pathlib import Path
from typing import Any

from pydantic import Field

from bus import ServiceBase, ServiceSettings, service_config
from bus.model_codec import SPEC_WAIT_S, wait_spec
from robot.rupture import new_breaks
from schemas import keys
from schemas.codec import BusDecodeError, decode, encode
from schemas.messages import (
    ModelUpdate,
    Reply,
    RestoreRequest,
    RuptureState,
    SnapshotInfo,
    SnapshotList,
    SnapshotRequest,
)
from services.model_store.store import (
    ModelStore,
    SnapshotNotFoundError,
    StoreCorruptError,
    atomic_write,
)

log = logging.getLogger("services.model_store")


class ModelStoreSettings(ServiceSettings):
    model_config = service_config("model_store")
    root: Path = Field(Path("runs/model_store"), description="folder of the stored models")


class ModelStoreService(ServiceBase):
    name = "model_store"

    def __init__(self, settings: ModelStoreSettings, **kw: Any) -> None:
        super().__init__(settings, **kw)
        self.store = ModelStore(settings.root, settings.robot)
        self.lock = threading.Lock()
        self.latest: ModelUpdate | None = None
        self.state: RuptureState | None = None
        self.snapshots_taken = 0
        self.corrupt = 0

    def setup(self) -> None:
        wait_spec(self, SPEC_WAIT_S)
        try:
            self.latest = self.store.latest()
        except StoreCorruptError as exc:
            self.corrupt += 1
            log.error("stored latest model refused: %s", exc)
        self.state = self._load_state()
        r = self.robot
        self.subscribe_latched(keys.model(r), ModelUpdate, self.on_model)
        self.subscribe_latched(keys.rupture(r), RuptureState, self.on_rupture)
        self.serve("latest", SnapshotRequest, self.on_latest)
        self.serve("rupture", SnapshotRequest, self.on_get_rupture)
        self.serve("snapshot", SnapshotRequest, self.on_snapshot)
        self.serve("list", SnapshotRequest, lambda _req: SnapshotList(snapshots=self.store.list()))
        self.serve("restore", RestoreRequest, self.on_restore)

    # --- the rupture state on disk -------------------------------------------------------------
    @property
    def _state_path(self) -> Path:
        return self.store.dir / "rupture.msgpack"

    def _load_state(self) -> RuptureState | None:
        if not self._state_path.exists():
            return None
        try:
            return decode(self._state_path.read_bytes(), RuptureState, key=str(self._state_path))
        except BusDecodeError as exc:
            self.corrupt += 1
            log.error("stored rupture state refused: %s", exc)
            return None

    # --- followers -----------------------------------------------------------------------------
    def on_model(self, update: ModelUpdate) -> None:
        with self.lock:
            if self.latest is not None and update.version <= self.latest.version:
                return
            self.store.save_latest(update)
            self.latest = update

    def on_rupture(self, state: RuptureState) -> None:
        with self.lock:
            if self.state is not None and state.version <= self.state.version:
                return
            broke = new_breaks(self.state, state)
            self.state = state
            atomic_write(self._state_path, encode(state))
            if broke and self.latest is not None:
                info = self.store.snapshot(
                    self.latest, state.reason or "rupture", list(state.r), state.t_ns
                )
                self.snapshots_taken += 1
                log.info(
                    "snapshot %s of model v%d (%s)",
                    info.snapshot_id,
                    info.model_version,
                    info.reason,
                )

    # --- requests ------------------------------------------------------------------------------
    def on_latest(self, _req: SnapshotRequest) -> ModelUpdate | Reply:
        with self.lock:
            if self.latest is None:
                return Reply(ok=False, error="no model in the store")
            return self.latest

    def on_get_rupture(self, _req: SnapshotRequest) -> RuptureState | Reply:
        with self.lock:
            if self.state is None:
                return Reply(ok=False, error="no rupture state in the store")
            return self.state

    def on_snapshot(self, req: SnapshotRequest) -> SnapshotInfo | Reply:
        with self.lock:
            if self.latest is None:
                return Reply(ok=False, error="no model in the store")
            r = list(self.state.r) if self.state is not None else list(self.latest.r)
            self.snapshots_taken += 1
            return self.store.snapshot(self.latest, req.reason, r, self.latest.t_ns)

    def on_restore(self, req: RestoreRequest) -> Reply:
        try:
            info, update = self.store.load_snapshot(req.snapshot_id)
        except (SnapshotNotFoundError, StoreCorruptError) as exc:
            return Reply(ok=False, error=str(exc))
        loaded = self.request("learner", "load_model", update, Reply, timeout_s=5.0)
        if not loaded.ok:
            return Reply(ok=False, error=f"learner refused the snapshot: {loaded.error}")
        detail: dict[str, Any] = {"snapshot_id": info.snapshot_id, **loaded.detail}
        if req.repaired_muscles:
            marked = self.request("verifier", "repaired", req, Reply, timeout_s=5.0)
            detail["verifier"] = marked.detail if marked.ok else marked.error
        log.info("restored %s: %s", info.snapshot_id, json.dumps(detail))
        return Reply(ok=True, detail=detail)

    def status_detail(self) -> dict[str, Any]:
        return {
            "stored_model_version": None if self.latest is None else self.latest.version,
            "snapshots": len(self.store.list()),
            "snapshots_taken": self.snapshots_taken,
            "corrupt_refused": self.corrupt,
            "root": str(self.store.dir),
        }


def main() -> int:
    settings = ModelStoreSettings.load()
    logging.basicConfig(level=settings.log_level, format="%(asctime)s %(name)s %(message)s")
    return ModelStoreService(settings).run()


__all__ = ["ModelStoreService", "ModelStoreSettings", "main"]
