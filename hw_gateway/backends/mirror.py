"""The mirror-mock backend: length commands are copied into the state, no physics.

It lets the controller, estimator and verifier be exercised over a real bus without MuJoCo. The
lengths follow the last command exactly; the tension is ``f_bias`` plus an optional spring that
pulls when a muscle is shortened below its resting length (its first command), so a pull test
sees a tension rise on an intact muscle and none on a muscle marked ruptured. A wire end that
came off (rupture (b), s mm) leaves the reading s mm short of every command, as stiffness control
leaves a real one once its motor has wound the slack in, until the length origin is set again.
Joint angles stay at the nominal posture.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hw_gateway.contract import OK, Code, Plant, Reading, Result
from robot.postures import rest_posture
from schemas.messages import RUPTURE_KINDS
from schemas.robot import RobotSpec


class MirrorConfig(BaseModel):
    """Configuration of the mirror-mock backend."""

    model_config = ConfigDict(extra="forbid")
    kind: Literal["mirror"] = "mirror"
    rest_length_mm: float = Field(0.0, description="length every muscle starts at [mm]")
    pull_stiffness_n_per_mm: float = Field(
        20.0, ge=0.0, description="tension rise per mm of shortening below the rest length [N/mm]"
    )

    def build(self, spec: RobotSpec) -> MirrorPlant:
        return MirrorPlant(spec, self)


class MirrorPlant(Plant):
    """Commands copied into state; ruptures of kind (a) zero a muscle's tension."""

    def __init__(self, spec: RobotSpec, config: MirrorConfig | None = None) -> None:
        super().__init__(spec)
        self.config = config or MirrorConfig()
        self._t_ns = 0
        self._length = np.full(spec.M, self.config.rest_length_mm)
        self._offset = np.zeros(spec.M)
        self._slip = np.zeros(spec.M)  # (b): mm the reading stays short of the command
        self._ruptured = np.zeros(spec.M, dtype=bool)
        self._rest = self._length.copy()
        self._written = False
        self._theta = rest_posture(spec)

    def _do_read(self) -> Reading:
        c = self.spec.control
        shortening = np.maximum(0.0, self._rest - self._length)
        tension = c.f_bias_n + self.config.pull_stiffness_n_per_mm * shortening
        tension = np.where(self._ruptured, 0.0, np.minimum(tension, c.tension_max_n))
        return Reading(self._t_ns, self._theta.copy(), tension, self._length + self._offset)

    def _do_write(self, l_ref_mm: np.ndarray) -> None:
        self._length = l_ref_mm - self._offset - self._slip
        if not self._written:
            self._rest, self._written = self._length.copy(), True

    def _do_advance(self) -> None:
        self._t_ns += round(self.period_s * 1e9)

    def _do_set_length_offset(self, number: int, length_mm: float) -> None:
        i = self.spec.muscle_index(number)
        self._offset[i] = length_mm - self._length[i]
        self._slip[i] = 0.0

    # --- sim controls (the mirror is a simulated backend) ----------------------------------
    def inject_rupture(
        self, number: int, kind: str, offset_mm: float = 0.0, hold_length_mm: float | None = None
    ) -> Result:
        i = self.spec.muscle_index(number)
        if kind == "a":
            self._ruptured[i] = True
        elif kind == "b":
            self._offset[i] -= offset_mm
            self._slip[i] += offset_mm
        elif kind == "motor_off":
            self._ruptured[i] = True  # no current: no tension, whatever is commanded
        else:
            return Result(Code.INVALID, f"rupture kind {kind!r} is not one of {RUPTURE_KINDS}")
        return OK

    def repair(self, number: int) -> Result:
        i = self.spec.muscle_index(number)
        self._ruptured[i] = False
        self._offset[i] = 0.0
        self._slip[i] = 0.0
        return OK

    def set_effect(self, name: str, params: dict[str, Any], enable: bool = True) -> Result:
        return Result(Code.UNSUPPORTED, "the mirror backend has no physical effects")
