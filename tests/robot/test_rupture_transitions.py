"""Rupture-state transitions: which muscles broke or were repaired between two states."""

from __future__ import annotations

from robot.rupture import new_breaks, repairs, robot_changed
from schemas.robots import load_robot
from tests.system.busutil import rupture

SPEC = load_robot("elbow1")


def test_new_breaks_and_repairs():
    assert new_breaks(None, rupture(SPEC, 1, broken=2)) == [1]
    assert new_breaks(rupture(SPEC, 1, broken=2), rupture(SPEC, 2, broken=2)) == []
    assert repairs(rupture(SPEC, 1, broken=2), rupture(SPEC, 2)) == [1]
    assert (
        repairs(None, rupture(SPEC, 1)) == [] and repairs(rupture(SPEC, 1), rupture(SPEC, 2)) == []
    )
    assert robot_changed(rupture(SPEC, 1, broken=2), rupture(SPEC, 2))
    assert not robot_changed(rupture(SPEC, 1), rupture(SPEC, 2))
