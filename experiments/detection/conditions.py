"""The conditions a false-alarm run can add: a robot with hidden effects, and a CPU hog.

- **Hidden effects.** The robot is a ROS 2 driver emulated over rmw_zenoh on its own router (as
  ``rmae demo --gateway ros2``), whose twin has joint friction the geometric model lacks and noisy
  sensors, as hardware does. The system runs compose's hw profile and sees the robot only through
  its ROS topics; it is never told these settings. The emulator has no repair, so such a run is
  intact only.
- **A CPU hog.** One busy process per core, for the whole run: the services then get their frames
  late and in bursts, as on a loaded computer.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

# the emulated robot's hidden twin settings: the demo's --gateway ros2 robot
HIDDEN_TWIN: dict[str, Any] = {
    "effects": [{"name": "joint_friction", "params": {"friction_nm": 0.1}}],
    "noise_theta_rad": 0.001,
    "noise_tension_n": 0.2,
    "noise_length_mm": 0.05,
}
HOG_CODE = "while True:\n    pass\n"


@contextmanager
def emulated_robot(robot: str, lockstep: bool, seed: int) -> Iterator[dict[str, Any]]:
    """The launcher's profile and environment for a robot behind the ROS 2 emulator."""
    import zenoh

    from bus.router import free_tcp_endpoint, router
    from hw_gateway.ros2.emulator import EmulatorSettings, RobotEmulator
    from hw_gateway.ros2.node import zenoh_config
    from schemas.robots import load_robot

    endpoint = free_tcp_endpoint()
    settings = EmulatorSettings(robot=robot, twin="sim", twin_fields={"seed": seed, **HIDDEN_TWIN},
                                lockstep=lockstep, zenoh_connect=[endpoint])  # fmt: skip
    with router([endpoint]), zenoh.open(zenoh_config("client", [endpoint])) as session:
        emu = RobotEmulator(settings, load_robot(robot), session).start()
        try:
            yield {"profile": "hw", "env": {"RMAE_ROS2_ZENOH_CONNECT": endpoint}}
        finally:
            emu.stop()


@contextmanager
def cpu_hog(n_procs: int | None = None) -> Iterator[list[int]]:
    """``n_procs`` busy processes (default: one per core) until the block ends; yields their
    ids."""
    n = n_procs if n_procs is not None else (os.cpu_count() or 1)
    if n < 1:
        raise ValueError(f"a CPU hog needs at least one process, got {n}")
    procs = [
        subprocess.Popen([sys.executable, "-c", HOG_CODE], stdin=subprocess.DEVNULL)
        for _ in range(n)
    ]
    try:
        yield [p.pid for p in procs]
    finally:
        for p in procs:  # each by its own id: nothing else is touched
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
            p.wait()
