"""The gateway's conformance suite, run unchanged against the ros2 backend and an emulated robot.

Each plant the suite makes gets its own emulated robot (lock-step; the mirror twin, then the
MuJoCo twin) in its own namespace, so two plants alive at once never hear each other's robot. The
suite's sim-controls test does not apply: a hardware backend offers no sim controls (ruptures are
injected inside the emulator instead, see test_emulator_process).
"""

from __future__ import annotations

import importlib.util
import itertools
from pathlib import Path

import pytest

from hw_gateway.contract import SimControls

_SUITE_PATH = Path(__file__).parents[1] / "gateway" / "test_conformance.py"
_spec = importlib.util.spec_from_file_location("gateway_conformance_suite", _SUITE_PATH)
assert _spec is not None and _spec.loader is not None
suite = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(suite)

NOT_FOR_HARDWARE = {"test_sim_controls_rupture_a_drops_tension"}
_names = itertools.count()


@pytest.fixture(params=["mirror", "sim"])
def make_plant(request, start_robot, make_gateway):
    """A ros2 plant talking to its own emulated robot, whose twin is the mirror or MuJoCo."""

    def _make(**overrides):
        ns = f"/elbow1_c{next(_names)}"
        start_robot(namespace=ns, twin=request.param)
        return make_gateway(namespace=ns, **overrides)

    return _make


def _adopt(name: str):
    fn = getattr(suite, name)
    if name in NOT_FOR_HARDWARE:
        return pytest.mark.skip(reason="hardware backends offer no SimControls")(fn)
    return fn


for _name in dir(suite):
    if _name.startswith("test_"):
        globals()[_name] = _adopt(_name)


def test_the_suite_was_adopted():
    adopted = [n for n in globals() if n.startswith("test_") and n != "test_the_suite_was_adopted"]
    assert len(adopted) >= 7


def test_ros2_plant_offers_no_sim_controls(make_plant):
    assert not isinstance(make_plant(), SimControls)
