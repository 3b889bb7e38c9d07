"""The detector process: ``sensors`` + model + r → ``anomaly`` (d_j and flags) per frame."""

from __future__ import annotations

import logging
import threading
from typing import Any

from pydantic import Field

from bus import ServiceBase, ServiceSettings, service_config
from bus.model_codec import SPEC_WAIT_S, follow, wait_spec
from bus.shell import CoreShell
from rmae.params import DetectParams
from schemas import keys
from schemas.messages import AnomalyReport, SensorFrame
from services.detector.core import DetectorCore

log = logging.getLogger("services.detector")


class DetectorSettings(ServiceSettings):
    model_config = service_config("detector")
    c_thre: float = Field(30.0, gt=0.0, description="C_detect_thre on d_j")
    n_data: int = Field(50, ge=2, description="N_detect_data: samples the anomaly model keeps")
    min_samples: int = Field(50, ge=2, description="samples needed before it flags anything")
    verify_timeout_s: float = Field(15.0, gt=0.0, description="resume without a verdict [s]")


class DetectorService(CoreShell, ServiceBase):
    name = "detector"

    def __init__(self, settings: DetectorSettings, **kw: Any) -> None:
        super().__init__(settings, **kw)
        self.ds = settings
        self.lock = threading.Lock()
        self.core: DetectorCore | None = None

    def setup(self) -> None:
        s = self.ds
        params = DetectParams(n_data=s.n_data, c_thre=s.c_thre, min_samples=s.min_samples)
        self.core = DetectorCore(
            wait_spec(self, SPEC_WAIT_S), params, verify_timeout_s=s.verify_timeout_s
        )
        self.out = self.publisher(keys.anomaly(self.robot), AnomalyReport)
        follow(self, self.on_model, self.on_rupture)
        # every frame counts (samples, a rupture's first frames): a deep queue, not the latest only
        self.subscribe(keys.sensors(self.robot), SensorFrame, self.on_frame, capacity=512)

    def status_detail(self) -> dict[str, Any]:
        return {} if self.core is None else self.core.detail()


def main() -> int:
    settings = DetectorSettings.load()
    logging.basicConfig(level=settings.log_level, format="%(asctime)s %(name)s %(message)s")
    return DetectorService(settings).run()
