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
    a_prime_hz: float = Field(
        10.0,
        ge=0.0,
        description="method A_prime while nothing is ruptured: A' at most this often in plant "
        "time [Hz], the plain estimate between (the paper's A at 100 Hz, A' at 10 Hz); with a "
        "muscle ruptured, and at 0, A' on every frame",
    )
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
        s = self.settings
        period_s = 1.0 / s.a_prime_hz if s.a_prime_hz > 0 else 0.0
        params = EstimateParams(a_prime_start=s.a_prime_start, a_prime_period_s=period_s)
        return EstimatorCore(spec, method=self.settings.method, params=params)

    def bind(self) -> None:
        self.output(keys.estimate(self.robot), Estimate)
        self.feed(keys.sensors(self.robot), SensorFrame, "on_frame", capacity=8)
