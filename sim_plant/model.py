"""Compiled twin model and the ids that name its parts, plus the true (wrapped) route lengths."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from schemas.robot import RobotSpec
from sim_plant.mjcf import build_mjcf, motor_joint, muscle_tendon, route_tendon


@dataclass(frozen=True)
class PlantIds:
    """MuJoCo indices by array position: muscles in paper order, joints in spec order."""

    tendon: np.ndarray  # (M,) muscle tendon ids
    route_tendon: np.ndarray  # (M,) route-friction tendon ids
    motor_joint: np.ndarray  # (M,) motor slide joint ids
    motor_dof: np.ndarray  # (M,) motor dof addresses
    motor_qpos: np.ndarray  # (M,) motor qpos addresses
    actuator: np.ndarray  # (M,) stiffness-loop actuators
    joint: np.ndarray  # (D,) hinge joint ids
    joint_dof: np.ndarray  # (D,)
    joint_qpos: np.ndarray  # (D,)
    body: dict[str, int]  # body name -> id


def compile_model(spec: RobotSpec) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(build_mjcf(spec))


def plant_ids(model: mujoco.MjModel, spec: RobotSpec) -> PlantIds:
    def ids(kind: mujoco.mjtObj, names: list[str]) -> np.ndarray:
        return np.array([mujoco.mj_name2id(model, kind, n) for n in names], dtype=np.int64)

    nums = spec.muscle_numbers
    mj = ids(mujoco.mjtObj.mjOBJ_JOINT, [motor_joint(n) for n in nums])
    jj = ids(mujoco.mjtObj.mjOBJ_JOINT, spec.joint_names)
    return PlantIds(
        tendon=ids(mujoco.mjtObj.mjOBJ_TENDON, [muscle_tendon(n) for n in nums]),
        route_tendon=ids(mujoco.mjtObj.mjOBJ_TENDON, [route_tendon(n) for n in nums]),
        motor_joint=mj,
        motor_dof=model.jnt_dofadr[mj].copy(),
        motor_qpos=model.jnt_qposadr[mj].copy(),
        actuator=ids(mujoco.mjtObj.mjOBJ_ACTUATOR, [f"m{n}_drive" for n in nums]),
        joint=jj,
        joint_dof=model.jnt_dofadr[jj].copy(),
        joint_qpos=model.jnt_qposadr[jj].copy(),
        body={
            b.name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b.name) for b in spec.bodies
        },
    )


class RouteProbe:
    """True route lengths (wrapped, as MuJoCo computes them) at given postures, no dynamics."""

    def __init__(self, spec: RobotSpec, model: mujoco.MjModel | None = None) -> None:
        self.spec = spec
        self.model = model if model is not None else compile_model(spec)
        self.data = mujoco.MjData(self.model)
        self.ids = plant_ids(self.model, spec)

    def route_lengths_mm(self, theta_rad: np.ndarray) -> np.ndarray:
        """(N, D) postures -> (N, M) route lengths [mm] (origin to insertion, wraps included)."""
        theta = np.atleast_2d(np.asarray(theta_rad, dtype=float))
        out = np.empty((theta.shape[0], self.spec.M))
        for n, th in enumerate(theta):
            self.data.qpos[self.ids.joint_qpos] = th
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_tendon(self.model, self.data)
            out[n] = self.data.ten_length[self.ids.route_tendon] * 1000.0
        return out

    def moment_jacobian(self, theta_rad: np.ndarray, h_rad: float = 1e-5) -> np.ndarray:
        """(N, D) -> (N, M, D): d route length [mm] / d theta [rad], central differences."""
        theta = np.atleast_2d(np.asarray(theta_rad, dtype=float))
        out = np.empty((theta.shape[0], self.spec.M, self.spec.D))
        for d in range(self.spec.D):
            step = np.zeros(self.spec.D)
            step[d] = h_rad
            up = self.route_lengths_mm(theta + step)
            dn = self.route_lengths_mm(theta - step)
            out[:, :, d] = (up - dn) / (2.0 * h_rad)
        return out
