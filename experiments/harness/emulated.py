"""The robot of ``--gateway ros2`` and of the hidden-effects runs: a ROS 2 driver emulated over
rmw_zenoh on its own router.

Its twin is not the nominal one: it has joint friction the geometric model lacks and noisy
sensors, as hardware does, and the system is never told these settings. The system runs compose's
hw profile (the ``ros2`` backend, told the robot's router through RMAE_ROS2_ZENOH_CONNECT) and
sees the robot only through its ROS topics; a planned rupture is made inside the emulator's twin,
so the system must find it in the data. The emulator has no repair.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

HIDDEN_TWIN: dict[str, Any] = {
    "effects": [{"name": "joint_friction", "params": {"friction_nm": 0.1}}],
    "noise_theta_rad": 0.001,
    "noise_tension_n": 0.2,
    "noise_length_mm": 0.05,
}


@contextmanager
def emulated_robot(robot: str, lockstep: bool, seed: int) -> Iterator[dict[str, Any]]:
    """The launcher's ``profile`` and ``env`` for the emulated robot, and ``inject``, which makes
    a scenario's rupture in its twin."""
    import zenoh

    from bus.router import free_tcp_endpoint, router
    from hw_gateway.ros2.emulator import EmulatorSettings, RobotEmulator
    from hw_gateway.ros2.node import zenoh_config
    from schemas.messages import Reply, SimRuptureRequest
    from schemas.robots import load_robot

    endpoint = free_tcp_endpoint()
    settings = EmulatorSettings(robot=robot, twin="sim", twin_fields={"seed": seed, **HIDDEN_TWIN},
                                lockstep=lockstep, zenoh_connect=[endpoint])  # fmt: skip
    with router([endpoint]), zenoh.open(zenoh_config("client", [endpoint])) as session:
        emu = RobotEmulator(settings, load_robot(robot), session).start()

        def inject(req: SimRuptureRequest) -> Reply:
            emu.inject_rupture(req.muscle, req.kind, req.offset_mm)
            return Reply(ok=True, detail={"injected_by": "ros2 robot emulator"})

        try:
            yield {"profile": "hw", "env": {"RMAE_ROS2_ZENOH_CONNECT": endpoint}, "inject": inject}
        finally:
            emu.stop()
