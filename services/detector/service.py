"""The detector process: ``sensors`` + model + r → ``anomaly`` (d_j and flags) per frame."""

from __future__ import annotations

import logging
import threading

from pydantic import Field

from bus import CoreService, ServiceSettings, service_config
from rmae.params import DetectParams
from robot.guard import ALARM_FRAMES, LOW_FRAC, SETTLE_FRAMES, RuptureGuard
from schemas import keys
from schemas.messages import (
    AnomalyReport,
    DetectorState,
    DetectorStateRequest,
    SensorFrame,
)
from schemas.robot import RobotSpec
from services.detector.core import DetectorCore

log = logging.getLogger("services.detector")


class DetectorSettings(ServiceSettings):
    model_config = service_config("detector")
    c_thre: float = Field(30.0, gt=0.0, description="C_detect_thre on d_j")
    n_data: int = Field(50, ge=2, description="N_detect_data: samples the anomaly model keeps")
    min_samples: int = Field(50, ge=2, description="samples needed before it flags anything")
    verify_timeout_s: float = Field(15.0, gt=0.0, description="resume without a verdict [s]")
    guard_low_frac: float = Field(
        LOW_FRAC, gt=0.0, lt=1.0, description="the guard's tension floor, as a fraction of f_bias"
    )
    guard_frames: int = Field(
        ALARM_FRAMES, ge=1, description="frames under the floor in a row before the guard alarms"
    )
    guard_settle_frames: int = Field(
        SETTLE_FRAMES, ge=0, description="frames after a new rupture state the guard stays quiet"
    )
    store_wait_s: float = Field(3.0, ge=0.0, description="how long to ask the model-store [s]")
    report_every: int = Field(
        10,
        ge=1,
        description="one anomaly report per this many quiet frames (each vouches for the ones "
        "before it); a frame with a flag, a suspect or a d_j near C is reported at once",
    )


class DetectorService(CoreService[DetectorSettings, DetectorCore]):
    name = "detector"
    settings_class = DetectorSettings
    follows = ("model", "rupture")

    def build_core(self, spec: RobotSpec) -> DetectorCore:
        s = self.settings
        params = DetectParams(n_data=s.n_data, c_thre=s.c_thre, min_samples=s.min_samples)
        guard = RuptureGuard.for_robot(
            spec, s.guard_low_frac, s.guard_frames, s.guard_settle_frames
        )
        return DetectorCore(
            spec,
            params,
            verify_timeout_s=s.verify_timeout_s,
            guard=guard,
            report_every=s.report_every,
        )

    def bind(self) -> None:
        r = self.robot
        self.output(keys.anomaly(r), AnomalyReport)
        self.output(keys.detector_state(r), DetectorState, latched=True)
        # every frame counts (samples, a rupture's first frames): a deep queue, not the latest only
        self.feed(keys.sensors(r), SensorFrame, "on_frame", capacity=512)
        # the kept window is asked for beside the frames: the guard watches from the first one
        self.with_core("hold_window")
        threading.Thread(
            target=self._adopt_kept_window, name="detector-window", daemon=True
        ).start()

    def _adopt_kept_window(self) -> None:
        """The window the model-store kept, so that a restarted detector is ready at once."""
        wait_s = self.settings.store_wait_s
        if not self.adopt_kept(
            "detector_state", DetectorStateRequest(), DetectorState, "adopt", wait_s
        ):
            log.warning("no answer from the model-store in %.0f s: the window starts empty", wait_s)
        self.with_core("release_window")
