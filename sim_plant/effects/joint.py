"""Joint-side effects: extra viscous damping in the hinges (the worked example of an effect)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from sim_plant.effects import register
from sim_plant.effects.base import Effect, EffectError, EffectParams, param

if TYPE_CHECKING:
    import mujoco
    import numpy as np

    from schemas.robot import RobotSpec
    from sim_plant.plant import SimPlant


class JointDampingParams(EffectParams):
    damping_nms_per_rad: float = param(
        0.5, "N m s/rad", 0.0, 50.0, "viscous damping added to the baseline of each hinge"
    )
    joint: int = param(0, "joint number", 0, 16, "1-based joint number; 0 = every joint")


class HingeEffect(Effect):
    """An effect on one hinge (``joint`` = 1-based number) or on every hinge (``joint`` = 0)."""

    def _joints(self, D: int) -> list[int]:
        j = int(self.params.joint)  # type: ignore[attr-defined]
        if j > D:
            raise EffectError(f"effect {self.name}: parameter joint: robot has {D} joints, got {j}")
        return list(range(D)) if j == 0 else [j - 1]

    def check(self, spec: RobotSpec) -> None:
        self._joints(spec.D)

    def _add_per_dof(self, values: np.ndarray, amount: float, plant: SimPlant) -> None:
        for j in self._joints(plant.spec.D):
            values[plant.ids.joint_dof[j]] += amount


@register
class JointDamping(HingeEffect):
    """Viscous damping beyond the baseline (bearing grease, cable drag): slows every motion."""

    name = "joint_damping"
    summary = "extra viscous damping in the hinge joints (tau = -b * dtheta/dt)"
    Params = JointDampingParams

    def on_model(self, model: mujoco.MjModel, plant: SimPlant) -> None:
        b = float(self.params.damping_nms_per_rad)  # type: ignore[attr-defined]
        self._add_per_dof(model.dof_damping, b, plant)
