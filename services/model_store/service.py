"""The model-store process: keeps every model the learner publishes, snapshots on (a)/(b).

Requests under ``svc/model_store/``: ``latest`` (the model for a learner starting without one),
``rupture`` (the kept rupture state), ``detector_state`` and ``learner_samples`` (the kept
detector window and learner sample store), ``snapshot``, ``list``, ``restore``. What is kept, and
when, is the core's (services.model_store.core); a restore's calls to the learner and the
verifier are the shell's.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from pydantic import Field

from bus import CoreService, ServiceSettings, service_config
from schemas import keys
from schemas.messages import (
    DetectorState,
    DetectorStateRequest,
    KeptRuptureRequest,
    LatestModelRequest,
    LearnerSamples,
    LearnerSamplesRequest,
    ModelUpdate,
    Reply,
    ReplyCode,
    RestoreRequest,
    RuptureState,
    SnapshotListRequest,
    SnapshotRequest,
)
from schemas.robot import RobotSpec
from services.model_store.core import ModelStoreCore
from services.model_store.store import ModelStore

log = logging.getLogger("services.model_store")


class ModelStoreSettings(ServiceSettings):
    model_config = service_config("model_store")
    root: Path = Field(Path("runs/model_store"), description="folder of the stored models")


class ModelStoreService(CoreService[ModelStoreSettings, ModelStoreCore]):
    name = "model_store"
    settings_class = ModelStoreSettings

    def build_core(self, spec: RobotSpec) -> ModelStoreCore:
        return ModelStoreCore.open(ModelStore(self.settings.root, self.settings.robot))

    def bind(self) -> None:
        r = self.robot
        # the stored models are kept as the learner sent them: followed undecoded
        self.feed(keys.model(r), ModelUpdate, "on_model", latched=True)
        self.feed(keys.rupture(r), RuptureState, "on_rupture", latched=True)
        self.feed(keys.detector_state(r), DetectorState, "on_window", latched=True)
        self.feed(keys.learner_samples(r), LearnerSamples, "on_samples", latched=True)
        self.answer("latest", LatestModelRequest, "on_latest")
        self.answer("rupture", KeptRuptureRequest, "on_kept_rupture")
        self.answer("snapshot", SnapshotRequest, "on_snapshot")
        self.answer("list", SnapshotListRequest, "on_list")
        self.answer("detector_state", DetectorStateRequest, "on_kept_window")
        self.answer("learner_samples", LearnerSamplesRequest, "on_kept_samples")
        self.serve("restore", RestoreRequest, self.on_restore)

    @property
    def latest(self) -> ModelUpdate | None:
        return None if self.core is None else self.core.latest

    @property
    def snapshots_taken(self) -> int:
        return 0 if self.core is None else self.core.snapshots_taken

    def on_restore(self, req: RestoreRequest) -> Reply:
        plan = self.with_core("restore_plan", req)
        if isinstance(plan, Reply):
            return plan
        info, update = plan
        loaded = self.request("learner", "load_model", update, Reply, timeout_s=5.0)
        if not loaded.ok:
            return Reply.fail(ReplyCode.FAILED, f"learner refused the snapshot: {loaded.error}")
        detail: dict[str, Any] = {"snapshot_id": info.snapshot_id, **loaded.detail}
        if req.repaired_muscles:
            marked = self.request("verifier", "repaired", req, Reply, timeout_s=5.0)
            detail["verifier"] = marked.detail if marked.ok else marked.error
        log.info("restored %s: %s", info.snapshot_id, json.dumps(detail))
        return Reply(ok=True, detail=detail)
