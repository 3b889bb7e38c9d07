"""The controller process: ``target`` + ``sensors`` + model + r → one ``command`` per frame."""

from __future__ import annotations

import logging
import threading
from typing import Any, Literal

from pydantic import Field

from bus import ServiceBase, ServiceSettings, service_config
from bus.model_codec import SPEC_WAIT_S, follow, wait_spec
from bus.shell import CoreShell
from rmae.params import ControlParams
from schemas import keys
from schemas.messages import JointTarget, LengthCommand, RuptureState, SensorFrame
from services.controller.core import ControllerCore

log = logging.getLogger("services.controller")


class ControllerSettings(ServiceSettings):
    model_config = service_config("controller")
    move_s: float = Field(2.0, ge=0.0, description="a new target's l_ref is sent over this [s]")
    use_rupture: bool = Field(True, description="False: the paper's controller w/o r")
    # "bias" adds w_bound‖min(0, f − f_bias)‖ to the paper's L_control, so no plan asks for less
    # than stiffness control holds. On elbow1's demo it takes the phase means of RMSE_control
    # (before the rupture / after it / after relearning) from 0.031 / 0.032 / 0.012 to
    # 0.014 / 0.017 / 0.009 rad (9 and 6 runs), and the cut muscle's d at the rupture is the same
    # with it and without. But the system (a) test's relearning check (after relearning within
    # 2x of before) failed with it in 2 of 31 runs of its ten-target plan, against once without
    # it, so the paper's L_control stays the default (README, "Running the system")
    tension_bound: Literal["none", "bias"] = Field(
        "none", description="bias: no planned tension under f_bias (not in the paper)"
    )


class ControllerService(CoreShell, ServiceBase):
    name = "controller"

    def __init__(self, settings: ControllerSettings, **kw: Any) -> None:
        super().__init__(settings, **kw)
        self.cs = settings
        self.lock = threading.Lock()
        self.core: ControllerCore | None = None

    def setup(self) -> None:
        spec = wait_spec(self, SPEC_WAIT_S)
        self.core = ControllerCore(
            spec,
            use_rupture=self.cs.use_rupture,
            move_s=self.cs.move_s,
            params=ControlParams(tension_bound=self.cs.tension_bound),
        )
        r = self.robot
        self.out = self.publisher(keys.command(r), LengthCommand)
        follow(self, self.on_model, self.on_rupture)
        self.subscribe(keys.target(r), JointTarget, self.on_target)
        self.subscribe(keys.sensors(r), SensorFrame, self.on_frame, capacity=8)

    def on_rupture(self, state: RuptureState) -> bool:
        changed = bool(super().on_rupture(state))
        if changed:
            log.info("rupture state v%d: r=%s", state.version, state.r)
        return changed

    def on_target(self, target: JointTarget) -> None:
        with self.lock:
            assert self.core is not None
            self.core.on_target(target)

    def status_detail(self) -> dict[str, Any]:
        c = self.core
        if c is None:
            return {}
        return {
            "solves": c.solves,
            "use_rupture": c.use_rupture,
            "tension_bound": c.params.tension_bound,
            **dict(c.ignored),
            "core_model_version": c.model_version,
            "core_rupture_version": c.rupture_version,
        }


def main() -> int:
    settings = ControllerSettings.load()
    logging.basicConfig(level=settings.log_level, format="%(asctime)s %(name)s %(message)s")
    return ControllerService(settings).run()
