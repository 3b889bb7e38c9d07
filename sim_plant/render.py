"""Offscreen pictures of a twin in a given posture (PNG), for reports and quick checks."""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from schemas.robot import RobotSpec
from sim_plant.model import compile_model, plant_ids
from sim_plant.statics import StaticsCommander


class RenderError(RuntimeError):
    """Offscreen rendering is unavailable or the request is invalid."""


def _headless_context() -> None:
    """Use EGL when there is no display, even if MuJoCo was imported before MUJOCO_GL was set."""
    import mujoco.rendering.classic.gl_context as gl

    if os.environ.get("DISPLAY") or os.environ.get("MUJOCO_GL", "egl") != "egl":
        return
    if gl.GLContext is not None and gl.GLContext.__module__.startswith("mujoco.egl"):
        return
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from mujoco.egl import GLContext

    gl.GLContext = GLContext


def render_image(
    spec: RobotSpec,
    theta_rad: np.ndarray,
    *,
    width: int = 640,
    height: int = 480,
    azimuth_deg: float = 120.0,
    elevation_deg: float = -15.0,
) -> np.ndarray:
    """(height, width, 3) uint8 image of ``spec`` at ``theta_rad``, wires tensioned for it."""
    theta = np.asarray(theta_rad, dtype=float).reshape(-1)
    if theta.shape != (spec.D,):
        raise RenderError(f"theta: expected {spec.D} joint angles, got {theta.size}")
    model = compile_model(spec)
    data = mujoco.MjData(model)
    ids = plant_ids(model, spec)
    data.qpos[ids.joint_qpos] = theta
    l_ref, _ = StaticsCommander(spec).command_mm(theta)
    data.qpos[ids.motor_qpos] = np.clip(l_ref / 1000.0, *model.jnt_range[ids.motor_joint].T)
    mujoco.mj_forward(model, data)
    cam = mujoco.MjvCamera()
    robot = [ids.body[b.name] for b in spec.bodies]
    span = data.xpos[robot]
    cam.lookat[:] = span.mean(axis=0)
    cam.distance = max(0.6, 2.5 * float(np.ptp(span, axis=0).max()))
    cam.azimuth, cam.elevation = azimuth_deg, elevation_deg
    try:
        _headless_context()
        with mujoco.Renderer(model, height, width) as renderer:
            renderer.update_scene(data, camera=cam)
            return np.array(renderer.render())
    except Exception as exc:  # MuJoCo raises plain errors when no GL context can be made
        msg = f"offscreen rendering failed ({exc}); set MUJOCO_GL=egl or osmesa"
        raise RenderError(msg) from exc


def render_png(spec: RobotSpec, theta_rad: np.ndarray, path: str | Path, **kw: float) -> Path:
    """Write the picture to ``path`` (PNG) and return the path."""
    import matplotlib.image

    img = render_image(spec, theta_rad, **kw)  # type: ignore[arg-type]
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    matplotlib.image.imsave(out, img)
    return out
