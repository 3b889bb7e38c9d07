"""Fixtures of the ros2 backend tests: a loopback router, emulated robots and gateway plants."""

from __future__ import annotations

import socket
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import zenoh

from hw_gateway.ros2.backend import Ros2Config, Ros2Plant
from hw_gateway.ros2.emulator import EmulatorSettings, RobotEmulator
from hw_gateway.ros2.node import zenoh_config
from schemas import load_robot
from schemas.robot import RobotSpec


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def elbow1() -> RobotSpec:
    return load_robot("elbow1")


@pytest.fixture(scope="session")
def router() -> Iterator[list[str]]:
    """A Python zenoh router on a free loopback port; yields the endpoints to connect to."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    conf = zenoh_config("router", listen=[endpoint])
    conf.insert_json5("scouting/delay", "0")
    with zenoh.open(conf):
        yield [endpoint]


@pytest.fixture
def start_robot(router: list[str], elbow1: RobotSpec) -> Iterator[Callable[..., RobotEmulator]]:
    """Starts an emulated robot (mirror twin, lock-step unless told otherwise) on the router."""
    made: list[tuple[RobotEmulator, zenoh.Session]] = []

    def _start(spec: RobotSpec | None = None, **fields: Any) -> RobotEmulator:
        settings = EmulatorSettings(**{"twin": "mirror", "lockstep": True, **fields},
                                    zenoh_connect=router)  # fmt: skip
        session = zenoh.open(zenoh_config("client", router))
        emu = RobotEmulator(settings, spec or elbow1, session).start()
        made.append((emu, session))
        return emu

    yield _start
    for emu, session in made:
        emu.stop()
        session.close()


@pytest.fixture
def make_gateway(router: list[str], elbow1: RobotSpec) -> Iterator[Callable[..., Ros2Plant]]:
    """Builds ros2 plants for elbow1 connected to the router (shut down after the test)."""
    made: list[Ros2Plant] = []

    def _make(spec: RobotSpec | None = None, **fields: Any) -> Ros2Plant:
        cfg = Ros2Config(**{"activate_timeout_s": 2.0, **fields}, zenoh_connect=router)
        plant = cfg.build(spec or elbow1)
        made.append(plant)
        return plant

    yield _make
    for p in made:
        p.shutdown()
