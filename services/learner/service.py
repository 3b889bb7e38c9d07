"""The learner process: the single writer of the latched ``model`` key.

At start it asks the model-store for the latest model; if there is none its core trains the
initial model from the geometric model (progress on its status) and publishes it as version 1.
Then it learns online from sensor frames, each sample once the detector reported its frame
clean, and publishes every update with the next version, and its sample store whenever that
changes (kept by the model-store; a restarted learner takes it back with the model). It pauses
on an anomaly and, on a new rupture state, drops its data and switches to L'_online
(services.learner.core).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import replace
from typing import Any, Literal

from pydantic import Field

from bus import CoreService, RequestError, ServiceSettings, service_config
from bus.model_codec import ModelRejectedError, decode_model
from rmae.params import DetectParams, InitParams, OnlineParams
from schemas import keys
from schemas.messages import (
    AnomalyReport,
    JointTarget,
    LatestModelRequest,
    LearnerSamples,
    LearnerSamplesRequest,
    ModelUpdate,
    ReplyCode,
    SensorFrame,
)
from schemas.robot import RobotSpec
from services.learner.core import LearnerCore

log = logging.getLogger("services.learner")


class LearnerSettings(ServiceSettings):
    model_config = service_config("learner")
    init_epochs: int = Field(100, ge=1, description="N_init_epoch")
    # rmae's default, as the 1-DOF experiment and the system tests' models use (README,
    # "Running the system", on larger initial sets)
    init_samples: int = Field(InitParams().n_samples, ge=100, description="geometric-model samples")
    seed: int = Field(0, ge=0)
    store_wait_s: float = Field(3.0, ge=0.0, description="how long to ask the model-store [s]")
    online_n_thre: int = Field(10, ge=1, description="N_online_thre")
    # the paper gives none: Adam's own default (experiments/README on other values)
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
    # the nominal posture under f_bias, where (0, 0, 0) contradicts the data, so "zero" is for a
    # robot calibrated at θ = 0. "calibration" puts the description's own calibration state
    # there (RobotSpec.calibration_state), as the 1-DOF experiment does. What each did in the
    # system's scenario: experiments/README.md, "The extra row".
    online_anchor: Literal["none", "calibration", "zero"] = Field(
        "none", description="extra row of every online update"
    )
    # off: the paper's system without verification (services.learner.core, ``verify``)
    verify: bool = Field(
        True,
        description="off: alarms do not pause learning and no sample is dropped as suspect or "
        "over the gate (the paper's run without verification)",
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


class LearnerService(CoreService[LearnerSettings, LearnerCore]):
    name = "learner"
    settings_class = LearnerSettings
    follows = ("rupture",)

    def build_core(self, spec: RobotSpec) -> LearnerCore:
        s = self.settings
        params = replace(
            OnlineParams(),
            n_thre=s.online_n_thre,
            n_data=min(OnlineParams().n_data, s.online_n_thre),
            lr=s.online_lr,
            **anchor_params(spec, s.online_anchor),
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
        return LearnerCore(
            spec,
            params,
            verify_timeout_s=s.verify_timeout_s,
            check_wait_s=s.check_wait_s,
            gate_frac=s.gate_frac,
            verify=s.verify,
        )

    def bind(self) -> None:
        r = self.robot
        self.output(keys.model(r), ModelUpdate, latched=True)
        self.output(keys.learner_samples(r), LearnerSamples, latched=True)
        self.feed(keys.anomaly(r), AnomalyReport, "on_anomaly", capacity=512)
        # every frame counts (samples, a rupture's first frames): a deep queue, not the latest only
        self.feed(keys.sensors(r), SensorFrame, "on_frame", capacity=512)
        self.feed(keys.target(r), JointTarget, "on_target", capacity=64)
        self.answer("load_model", ModelUpdate, "on_load_model")
        threading.Thread(target=self._first_model, name="learner-boot", daemon=True).start()

    def _first_model(self) -> None:
        """The model-store's latest model, else a newly trained one."""
        assert self.core is not None
        kept = self._from_store()
        if kept is not None:
            try:
                model = decode_model(kept, self.core.spec)
                self.with_core("hold_samples")
                self.emit(self.with_core("install", model, "online", kept.t_ns))
                log.info("model v%d from the model-store", model.version)
                self._adopt_kept_samples()
                return
            except ModelRejectedError as exc:
                log.warning("the model-store's model is unusable (%s): training anew", exc)
        s = self.settings
        params = replace(InitParams(), epochs=s.init_epochs, n_samples=s.init_samples)
        # outside the lock: the handlers find no model yet and skip their frames meanwhile
        model = self.core.train_initial(params, seed=s.seed)
        self.emit(self.with_core("install", model, "initial", 0))

    def _adopt_kept_samples(self) -> None:
        """The sample store the model-store kept, so that a restarted learner keeps its data."""
        req, wait_s = LearnerSamplesRequest(), self.settings.store_wait_s
        if not self.adopt_kept("learner_samples", req, LearnerSamples, "adopt_samples", wait_s):
            log.warning(
                "the model-store kept a model but answered no sample store in %.0f s: the "
                "store starts from the samples taken since the restart",
                wait_s,
            )
        self.with_core("release_samples")

    def _from_store(self) -> ModelUpdate | None:
        end = time.monotonic() + self.settings.store_wait_s
        while not self.stop_event.is_set():
            try:
                kept: ModelUpdate = self.request(
                    "model_store", "latest", LatestModelRequest(), ModelUpdate, timeout_s=1.0
                )
                return kept
            except RequestError as exc:
                if exc.code is ReplyCode.NOT_FOUND or time.monotonic() >= end:
                    return None
            time.sleep(0.2)
        return None
