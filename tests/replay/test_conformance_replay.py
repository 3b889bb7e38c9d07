"""The gateway's conformance suite, run unchanged against the replay backend.

A replay plant plays a log: it checks and records every command but cannot act on it, so the
suite's tests hold as they are (a refused command moves nothing; the same log gives the same run;
time advances one recorded period per ``advance``). Only the sim-controls test cannot apply: a
recording cannot be ruptured, it holds whatever happened when it was made.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from hw_gateway.contract import SimControls

_SUITE_PATH = Path(__file__).parents[1] / "gateway" / "test_conformance.py"
_spec = importlib.util.spec_from_file_location("gateway_conformance_suite_replay", _SUITE_PATH)
assert _spec is not None and _spec.loader is not None
suite = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(suite)

NOT_FOR_REPLAY = {"test_sim_controls_rupture_a_drops_tension"}


@pytest.fixture
def make_plant(make_replay):
    return make_replay


def _adopt(name: str):
    fn = getattr(suite, name)
    if name in NOT_FOR_REPLAY:
        return pytest.mark.skip(reason="a recording offers no SimControls: it cannot be ruptured")(
            fn
        )
    return fn


for _name in dir(suite):
    if _name.startswith("test_"):
        globals()[_name] = _adopt(_name)


def test_the_suite_was_adopted():
    adopted = [n for n in globals() if n.startswith("test_") and n != "test_the_suite_was_adopted"]
    assert len(adopted) >= 7


def test_replay_offers_no_sim_controls(make_plant):
    assert not isinstance(make_plant(), SimControls)
