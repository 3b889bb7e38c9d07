"""The estimator process: ``sensors`` + model + r → one ``estimate`` per frame."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from bus import CoreService, ServiceSettings, service_config
from rmae.params import EstimateParams
from schemas import keys
from schemas.messages import Estimate, SensorFrame
from schemas.robot import RobotSpec
from services.estimator.core import EstimatorCore


class EstimatorSettings(ServiceSettings):
    model_config = service_config("estimator")
    method: Literal["plain", "A", "A_prime"] = Field("A_prime", description="paper's method")
    a_prime_start: Literal["reading", "substituted"] = Field(
        "substituted",
        description="A' z-search start: the raw readings (paper) or method A's substitution of "
        "the ruptured muscles' f and l (a cut wire's motor winds far off: see EstimateParams)",
    )


class EstimatorService(CoreService[EstimatorSettings, EstimatorCore]):
    name = "estimator"
    settings_class = EstimatorSettings
    follows = ("model", "rupture")

    def build_core(self, spec: RobotSpec) -> EstimatorCore:
        params = EstimateParams(a_prime_start=self.settings.a_prime_start)
        return EstimatorCore(spec, method=self.settings.method, params=params)

    def bind(self) -> None:
        self.output(keys.estimate(self.robot), Estimate)
        self.feed(keys.sensors(self.robot), SensorFrame, "on_frame", capacity=8)
