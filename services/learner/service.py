"""The learner process: the single writer of the latched ``model`` key.

At start it asks the model-store for the latest model; if there is none it trains the initial
model from the geometric model (progress on its status) and publishes it as version 1. Then it
learns online from sensor frames, each sample once the detector reported its frame clean, and
publishes every update with the next version. It pauses on an anomaly and, on a new rupture
state, drops its data and switches to L'_online.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import replace
from typing import Any, Literal

from pydantic import Field

from bus import RequestError, ServiceBase, ServiceSettings, service_config
from bus.model_codec import (
    SPEC_WAIT_S,
    ModelRejectedError,
    decode_model,
    encode_model,
    follow,
    wait_spec,
)
from rmae.model import RmaeModel
from rmae.params import DetectParams, InitParams, OnlineParams
from rmae.training import train_initial
from robot.geometry import GeometricModel
from schemas import keys
from schemas.messages import (
    AnomalyReport,
    JointTarget,
    ModelUpdate,
    Reply,
    RuptureState,
    SensorFrame,
    SnapshotRequest,
)
from schemas.robot import RobotSpec
from services.learner.core import LearnerCore

log = logging.getLogger("services.learner")


class LearnerSettings(ServiceSettings):
    model_config = service_config("learner")
    init_epochs: int = Field(100, ge=1, description="N_init_epoch")
    # rmae's default (as the 1-DOF experiment and the system tests' models): from 20 000 samples,
    # relearning after a rupture ended about 4x worse in the demo (README, "Running the system")
    init_samples: int = Field(InitParams().n_samples, ge=100, description="geometric-model samples")
    seed: int = Field(0, ge=0)
    store_wait_s: float = Field(3.0, ge=0.0, description="how long to ask the model-store [s]")
    online_n_thre: int = Field(10, ge=1, description="N_online_thre")
    # lower learns the intact arm better and relearns slower after a rupture (experiments/README)
    online_lr: float = Field(
        OnlineParams().lr, gt=0.0, le=1.0, description="Adam's step size in the online updates"
    )
    verify_timeout_s: float = Field(15.0, gt=0.0, description="resume without a verdict [s]")
    check_wait_s: float = Field(
        5.0, ge=0.0, description="a sample waits this long for its anomaly report [s]; 0: none"
    )
    gate_frac: float | None = Field(
        DetectParams().gate_frac,
        gt=0.0,
        description="drop a sample whose frame has an intact muscle's d_j over this · C "
        "(the detector's gate); unset: learn every clean sample",
    )
    # The extra row of every online update. The paper's (0, 0, 0) row is its robot's calibration
    # state (encoders zeroed at θ = 0 with slack wires); the shipped descriptions zero them at
    # the nominal posture under f_bias, where (0, 0, 0) contradicts the data (online learning then
    # made elbow1's control worse: 0.039 → 0.175 rad in the 1-DOF experiment), so "zero" is for
    # a robot calibrated at θ = 0. "calibration" puts the description's own calibration state
    # there (RobotSpec.calibration_state), as the 1-DOF experiment does. Not the default here: in
    # the system test's scenario it lowered the error before a rupture but relearning after it
    # did worse (after/before 0.39–1.95 in four runs, 0.20–0.69 in six without the row).
    online_anchor: Literal["none", "calibration", "zero"] = Field(
        "none", description="extra row of every online update"
    )


def anchor_params(spec: RobotSpec, anchor: str) -> dict[str, Any]:
    """OnlineParams fields for ``anchor``; "calibration" falls back to none without a posture."""
    if anchor != "calibration":
        return {"anchor": anchor}
    cal = spec.calibration_state()
    if cal is None:
        log.warning("%s has no nominal_theta_rad: online updates get no extra row", spec.name)
        return {"anchor": "none"}
    theta, l_mm = cal
    return {"anchor": "calibration", "anchor_theta_rad": theta, "anchor_l_mm": l_mm}


class LearnerService(ServiceBase):
    name = "learner"

    def __init__(self, settings: LearnerSettings, **kw: Any) -> None:
        super().__init__(settings, **kw)
        self.ls = settings
        self.lock = threading.Lock()
        self.core: LearnerCore | None = None
        self.phase: Literal["starting", "training", "online"] = "starting"
        self.progress: dict[str, Any] = {}
        self._boot: threading.Thread | None = None

    def setup(self) -> None:
        spec = wait_spec(self, SPEC_WAIT_S)
        params = replace(
            OnlineParams(),
            n_thre=self.ls.online_n_thre,
            n_data=min(OnlineParams().n_data, self.ls.online_n_thre),
            lr=self.ls.online_lr,
            **anchor_params(spec, self.ls.online_anchor),
        )
        log.info(
            "online learning: N_thre %d, N_data %d, %d epochs of minibatches of %d, Adam lr %g, "
            "extra row %s",
            params.n_thre,
            params.n_data,
            params.epochs,
            params.batch_size,
            params.lr,
            params.anchor_kind,
        )
        self.core = LearnerCore(
            spec,
            params,
            verify_timeout_s=self.ls.verify_timeout_s,
            check_wait_s=self.ls.check_wait_s,
            gate_frac=self.ls.gate_frac,
        )
        r = self.robot
        self.out = self.latched(keys.model(r), ModelUpdate)
        follow(self, None, self.on_rupture)
        self.subscribe(keys.anomaly(r), AnomalyReport, self.on_anomaly, capacity=512)
        # every frame counts (samples, a rupture's first frames): a deep queue, not the latest only
        self.subscribe(keys.sensors(r), SensorFrame, self.on_frame, capacity=512)
        self.subscribe(keys.target(r), JointTarget, self.on_target, capacity=64)
        self.serve("load_model", ModelUpdate, self.on_load_model)
        self._boot = threading.Thread(target=self._start_model, name="learner-boot", daemon=True)
        self._boot.start()

    # --- the first model -----------------------------------------------------------------------
    def _start_model(self) -> None:
        spec = wait_spec(self, SPEC_WAIT_S)
        update = self._from_store()
        if update is not None:
            try:
                model = decode_model(update, spec)
                self._install(model, "online", update.t_ns)
                log.info("model v%d from the model-store", model.version)
                return
            except ModelRejectedError as exc:
                log.warning("the model-store's model is unusable (%s): training anew", exc)
        self.phase = "training"
        params = replace(InitParams(), epochs=self.ls.init_epochs, n_samples=self.ls.init_samples)
        geo = GeometricModel(spec)
        t0 = time.monotonic()

        def progress(epoch: int, epochs: int, train: float, test: float) -> None:
            self.progress = {
                "epoch": epoch,
                "epochs": epochs,
                "train_loss": train,
                "test_loss": test,
                "elapsed_s": round(time.monotonic() - t0, 2),
            }

        model, report = train_initial(
            spec.name,
            spec.D,
            spec.M,
            geo.sample,
            params,
            seed=self.ls.seed,
            progress=progress,
            show_bar=False,
        )
        model.version = 1
        self.progress["errors"] = report.errors
        log.info("initial model trained in %.1f s: %s", time.monotonic() - t0, report.errors)
        self._install(model, "initial", 0)

    def _from_store(self) -> ModelUpdate | None:
        end = time.monotonic() + self.ls.store_wait_s
        while not self.stop_event.is_set():
            try:
                return self.request(
                    "model_store",
                    "latest",
                    SnapshotRequest(reason="latest"),
                    ModelUpdate,
                    timeout_s=1.0,
                )
            except RequestError as exc:
                if "no model" in str(exc) or time.monotonic() >= end:
                    return None
            time.sleep(0.2)
        return None

    def _install(
        self, model: RmaeModel, origin: Literal["initial", "online", "restored"], t_ns: int
    ) -> None:
        with self.lock:
            assert self.core is not None
            self.core.set_model(model)
            self.phase = "online"
            self.out.put(encode_model(model, t_ns, origin))
        self.model_version = model.version

    # --- handlers ------------------------------------------------------------------------------
    def on_load_model(self, update: ModelUpdate) -> Reply:
        """A restored snapshot: it becomes the current model under the next version."""
        model = decode_model(update, wait_spec(self, 5.0))
        with self.lock:
            assert self.core is not None
            current = self.core.model.version if self.core.model is not None else 0
            model.version = max(current, update.version) + 1
        self._install(model, "restored", update.t_ns)
        return Reply(ok=True, detail={"model_version": model.version})

    def on_target(self, target: JointTarget) -> None:
        with self.lock:
            assert self.core is not None
            self.core.on_target(target)

    def on_anomaly(self, report: AnomalyReport) -> None:
        with self.lock:
            assert self.core is not None
            if self.core.on_anomaly(report):
                self._publish(report.t_ns)

    def on_rupture(self, state: RuptureState) -> None:
        with self.lock:
            assert self.core is not None
            self.core.on_rupture(state)

    def on_frame(self, frame: SensorFrame) -> None:
        with self.lock:
            assert self.core is not None
            if self.core.on_frame(frame):
                self._publish(frame.t_ns)

    def _publish(self, t_ns: int) -> None:
        """Publish the core's updated model (the caller holds the lock)."""
        assert self.core is not None and self.core.model is not None
        self.out.put(encode_model(self.core.model, t_ns, "online"))
        self.model_version = self.core.model.version

    def status_detail(self) -> dict[str, Any]:
        core = {} if self.core is None else self.core.detail()
        return {"phase": self.phase, "progress": self.progress, **core}


def main() -> int:
    settings = LearnerSettings.load()
    logging.basicConfig(level=settings.log_level, format="%(asctime)s %(name)s %(message)s")
    return LearnerService(settings).run()
