"""MuJoCo twins built from a RobotSpec: physical effects, rupture injection, the geometric model."""

import os

if not os.environ.get("DISPLAY"):
    # headless: offscreen rendering needs EGL; MuJoCo picks its GL backend at import time
    os.environ.setdefault("MUJOCO_GL", "egl")
