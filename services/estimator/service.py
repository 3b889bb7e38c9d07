"""The estimator process: ``sensors`` + model + r → one ``estimate`` per frame."""

from __future__ import annotations

import logging
import threading
from typing import Any, Literal

from pydantic import Field

from bus import ServiceBase, ServiceSettings, service_config
from bus.model_codec import SPEC_WAIT_S, follow, wait_spec
from bus.shell import CoreShell
from rmae.params import EstimateParams
from schemas import keys
from schemas.messages import Estimate, SensorFrame
from services.estimator.core import EstimatorCore

log = logging.getLogger("services.estimator")


class EstimatorSettings(ServiceSettings):
    model_config = service_config("estimator")
    method: Literal["plain", "A", "A_prime"] = Field("A_prime", description="paper's method")
    a_prime_start: Literal["reading", "substituted"] = Field(
        "substituted",
        description="A' z-search start: the raw readings (paper) or method A's substitution of "
        "the ruptured muscles' f and l (a cut wire's motor winds far off: see EstimateParams)",
    )


class EstimatorService(CoreShell, ServiceBase):
    name = "estimator"

    def __init__(self, settings: EstimatorSettings, **kw: Any) -> None:
        super().__init__(settings, **kw)
        self.es = settings
        self.lock = threading.Lock()
        self.core: EstimatorCore | None = None

    def setup(self) -> None:
        self.core = EstimatorCore(
            wait_spec(self, SPEC_WAIT_S),
            method=self.es.method,
            params=EstimateParams(a_prime_start=self.es.a_prime_start),
        )
        self.out = self.publisher(keys.estimate(self.robot), Estimate)
        follow(self, self.on_model, self.on_rupture)
        self.subscribe(keys.sensors(self.robot), SensorFrame, self.on_frame, capacity=8)

    def status_detail(self) -> dict[str, Any]:
        c = self.core
        if c is None:
            return {}
        return {"method": c.method, "a_prime_start": c.params.a_prime_start, **dict(c.ignored)}


def main() -> int:
    settings = EstimatorSettings.load()
    logging.basicConfig(level=settings.log_level, format="%(asctime)s %(name)s %(message)s")
    return EstimatorService(settings).run()
