"""The controller process: ``target`` + ``sensors`` + model + r → one ``command`` per frame."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from bus import CoreService, ServiceSettings, service_config
from rmae.params import ControlParams
from schemas import keys
from schemas.messages import JointTarget, LengthCommand, SensorFrame
from schemas.robot import RobotSpec
from services.controller.core import ControllerCore


class ControllerSettings(ServiceSettings):
    model_config = service_config("controller")
    move_s: float = Field(2.0, ge=0.0, description="a new target's l_ref is sent over this [s]")
    use_rupture: bool = Field(True, description="False: the paper's controller w/o r")
    # "bias" adds w_bound‖min(0, f − f_bias)‖ to the paper's L_control, so that no plan asks for
    # less tension than stiffness control holds; the paper's L_control stays the default
    # (README, "Running the system", gives what each measured)
    tension_bound: Literal["none", "bias"] = Field(
        "none", description="bias: no planned tension under f_bias (not in the paper)"
    )


class ControllerService(CoreService[ControllerSettings, ControllerCore]):
    name = "controller"
    settings_class = ControllerSettings
    follows = ("model", "rupture")

    def build_core(self, spec: RobotSpec) -> ControllerCore:
        s = self.settings
        params = ControlParams(tension_bound=s.tension_bound)
        return ControllerCore(spec, use_rupture=s.use_rupture, move_s=s.move_s, params=params)

    def bind(self) -> None:
        self.output(keys.command(self.robot), LengthCommand)
        self.feed(keys.target(self.robot), JointTarget, "on_target")
        self.feed(keys.sensors(self.robot), SensorFrame, "on_frame", capacity=8)
