"""The motor-driver side of a twin, written into a compiled model: stiffness loop, stops, ruptures.

f_send = f_bias + max(0, K (l - l_ref)), clipped to tension_max, is a ``general`` actuator on
each motor slide s (gear -1, so its force winds the wire in): gain -K on ctrl = l_ref [mm], affine
bias f_bias + K a - 1000 K (-s) with a = the encoder's offset [mm] (l = 1000 s + a), and the force
range [f_bias, tension_max] doing both the max and the clip. The over-wind limit (l never more than
dl_verify_max below l_ref) is the slide's lower stop, moved with every command.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from schemas.messages import RuptureKind
from schemas.robot import ControlSpec
from sim_plant.model import PlantIds

# model fields an effect's on_model may change; restored to their compiled values before hooks run
TUNABLE = (
    "dof_damping",
    "dof_frictionloss",
    "dof_armature",
    "tendon_stiffness",
    "tendon_stiffnesspoly",
    "tendon_lengthspring",
    "tendon_frictionloss",
    "tendon_damping",
    "jnt_range",
    "actuator_gainprm",
    "actuator_biasprm",
    "actuator_forcerange",
)


@dataclass(frozen=True)
class Rupture:
    """(a) no force transmitted (optionally with the length reading held); (b) origin offset;
    motor_off: the wire stays attached but its motor gets no current (the joint back-drives it)."""

    kind: RuptureKind
    offset_mm: float = 0.0
    hold_length_mm: float | None = None


def apply_ruptures(model: mujoco.MjModel, ids: PlantIds, ruptures: dict[int, Rupture]) -> None:
    """(a): the wire's elastic element and route friction vanish; (b): its rest length grows;
    motor_off changes no wire (its drive is cut in ``set_drives``)."""
    for i, r in ruptures.items():
        t = ids.tendon[i]
        if r.kind == "motor_off":
            continue
        if r.kind == "a":
            model.tendon_stiffness[t] = 0.0
            model.tendon_stiffnesspoly[t] = 0.0
            model.tendon_frictionloss[ids.route_tendon[i]] = 0.0
        else:
            model.tendon_lengthspring[t, 1] += r.offset_mm / 1000.0


def set_drives(
    model: mujoco.MjModel,
    ids: PlantIds,
    c: ControlSpec,
    offset_mm: np.ndarray,
    locked: list[int],
) -> None:
    """The stiffness-loop gains for encoder offsets ``offset_mm``; ``locked`` motors (held, or
    without current) get none: their slide moves only as the wire pulls it."""
    K, act = c.k_stiff_n_per_mm, ids.actuator
    model.actuator_gainprm[act, 0] = -K
    model.actuator_biasprm[act, 0] = c.f_bias_n + K * offset_mm
    model.actuator_biasprm[act, 1] = -1000.0 * K
    model.actuator_biasprm[act, 2] = 0.0
    model.actuator_forcerange[act] = (c.f_bias_n, c.tension_max_n)
    for i in locked:
        model.actuator_gainprm[act[i], 0] = 0.0
        model.actuator_biasprm[act[i], :3] = 0.0
        model.actuator_forcerange[act[i]] = (0.0, 0.0)


def set_command(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    ids: PlantIds,
    c: ControlSpec,
    l_ref_mm: np.ndarray,
    offset_mm: np.ndarray,
    travel_m: tuple[np.ndarray, np.ndarray],
) -> None:
    """ctrl = l_ref and the over-wind stop that goes with it (the per-period fast path)."""
    lo = (l_ref_mm - c.dl_verify_max_mm - offset_mm) / 1000.0
    model.jnt_range[ids.motor_joint, 0] = np.clip(lo, *travel_m)
    data.ctrl[ids.actuator] = l_ref_mm
