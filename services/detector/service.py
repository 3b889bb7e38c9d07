"""The detector process: ``sensors`` + model + r → ``anomaly`` (d_j and flags) per frame."""

from __future__ import annotations

from pydantic import Field

from bus import CoreService, ServiceSettings, service_config
from rmae.params import DetectParams
from schemas import keys
from schemas.messages import AnomalyReport, SensorFrame
from schemas.robot import RobotSpec
from services.detector.core import DetectorCore


class DetectorSettings(ServiceSettings):
    model_config = service_config("detector")
    c_thre: float = Field(30.0, gt=0.0, description="C_detect_thre on d_j")
    n_data: int = Field(50, ge=2, description="N_detect_data: samples the anomaly model keeps")
    min_samples: int = Field(50, ge=2, description="samples needed before it flags anything")
    verify_timeout_s: float = Field(15.0, gt=0.0, description="resume without a verdict [s]")


class DetectorService(CoreService[DetectorSettings, DetectorCore]):
    name = "detector"
    settings_class = DetectorSettings
    follows = ("model", "rupture")

    def build_core(self, spec: RobotSpec) -> DetectorCore:
        s = self.settings
        params = DetectParams(n_data=s.n_data, c_thre=s.c_thre, min_samples=s.min_samples)
        return DetectorCore(spec, params, verify_timeout_s=s.verify_timeout_s)

    def bind(self) -> None:
        self.output(keys.anomaly(self.robot), AnomalyReport)
        # every frame counts (samples, a rupture's first frames): a deep queue, not the latest only
        self.feed(keys.sensors(self.robot), SensorFrame, "on_frame", capacity=512)
