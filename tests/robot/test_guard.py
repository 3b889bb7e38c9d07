"""The model-free guard: low tension for long enough raises, any low frame is suspect, a muscle
found working is muted until it recovers, ruptured muscles are not watched."""

from __future__ import annotations

import numpy as np
import pytest

from robot.guard import ALARM_FRAMES, LOW_FRAC, RuptureGuard
from schemas.robots import load_robot

SPEC = load_robot("elbow1")


def _guard() -> RuptureGuard:
    return RuptureGuard.for_control(SPEC.control)


def test_thresholds_come_from_the_description() -> None:
    g = _guard()
    assert g.f_low_n == pytest.approx(LOW_FRAC * SPEC.control.f_bias_n)
    assert g.alarm_frames == ALARM_FRAMES
    with pytest.raises(ValueError, match="low_frac"):
        RuptureGuard.for_control(SPEC.control, low_frac=1.5)
    with pytest.raises(ValueError, match="alarm_frames"):
        RuptureGuard.for_control(SPEC.control, alarm_frames=0)


def test_a_collapse_is_suspect_at_once_and_raised_after_the_alarm_frames() -> None:
    g = _guard()
    for _ in range(50):
        assert g.check([15.0, 16.0, 30.0]).suspect == []
    seen = [g.check([15.0, 0.0, 30.0]) for _ in range(ALARM_FRAMES)]
    assert all(s.suspect == [1] for s in seen)
    assert all(s.raised == [] for s in seen[:-1]) and seen[-1].raised == [1]
    # a dip shorter than the alarm window (a fast move) is suspect, never raised
    g2 = _guard()
    dips = [g2.check([15.0, 2.0, 30.0]) for _ in range(ALARM_FRAMES - 1)]
    assert g2.check([15.0, 16.0, 30.0]).raised == [] and not any(d.raised for d in dips)


def test_ruptured_muscles_are_not_watched_and_a_cleared_one_waits_for_recovery() -> None:
    g = _guard()
    for _ in range(ALARM_FRAMES):
        last = g.check([15.0, 0.0, 30.0], r=[1, 0, 1])
    assert last.raised == [] and last.suspect == []
    g = _guard()
    for _ in range(ALARM_FRAMES):
        g.check([15.0, 0.0, 30.0])
    g.clear(1)
    assert g.check([15.0, 0.0, 30.0]).raised == []  # still low: muted
    for _ in range(ALARM_FRAMES):
        g.check([15.0, 15.0, 30.0])  # recovered
    for _ in range(ALARM_FRAMES):
        again = g.check([15.0, 0.0, 30.0])
    assert again.raised == [1], "a new collapse after recovery is raised again"


def test_intact_fast_motion_on_the_twins_stays_over_the_floor() -> None:
    """The floor's margin, measured on the twin: fast moves (0.3 s ramps) under the statics
    commands never take an intact muscle under the guard's floor for a whole alarm window."""
    from sim_plant.plant import SimPlant
    from sim_plant.runner import random_targets
    from sim_plant.statics import StaticsCommander

    for robot in ("elbow1", "arm5"):
        spec = load_robot(robot)
        plant, com = SimPlant(spec, seed=1), StaticsCommander(spec)
        g = RuptureGuard.for_control(spec.control)
        l_prev = plant.l_ref_mm.copy()
        raised = 0
        for theta in random_targets(spec, 6, np.random.default_rng(2)):
            goal = com.command_mm(theta)[0]
            for k in range(120):
                plant.set_length_command(l_prev + min(1.0, (k + 1) / 30) * (goal - l_prev))
                plant.advance_period()
                raised += len(g.check(plant.read().tension_n).raised)
            l_prev = goal
        assert raised == 0, robot


def test_after_a_new_rupture_state_the_guard_settles_before_it_raises() -> None:
    g = RuptureGuard.for_control(SPEC.control, settle_frames=50)
    g.settle()
    seen = [g.check([15.0, 0.0, 30.0]) for _ in range(60)]
    assert all(s.suspect == [1] for s in seen), "its frames stay suspect"
    assert not any(s.raised for s in seen[:50]) and seen[50].raised == [1]


def test_a_wire_end_that_comes_off_and_catches_in_the_window_is_raised_when_it_ends() -> None:
    """(b) in the settling window: low while the motor winds its slack in (57 mm), taut again
    before the window ends; raised at its end and on every frame after, until a verdict."""
    g = RuptureGuard.for_control(SPEC.control, settle_frames=50)
    assert g.wind_mm == SPEC.control.dl_verify_thre_mm
    l = np.array([100.0, 120.0, 90.0])
    g.settle()
    for _ in range(5):
        assert g.check([15.0, 16.0, 30.0], length_mm=l).raised == []
    for k in range(20):  # the end off: no tension while #2 winds 3 mm a frame
        seen = g.check([15.0, 0.0, 30.0], length_mm=l - [0.0, 3.0 * (k + 1), 0.0])
        assert seen.raised == [] and seen.suspect == [1]
    for _ in range(24):  # caught 60 mm short, taut: nothing raised inside the window
        seen = g.check([15.0, 16.0, 30.0], length_mm=l - [0.0, 60.0, 0.0])
        assert seen.raised == [] and seen.suspect == [1], "taut, but its frames stay out"
    assert g.check([15.0, 16.0, 30.0], length_mm=l - [0.0, 60.0, 0.0]).raised == [1]
    assert g.check([15.0, 16.0, 30.0], length_mm=l - [0.0, 60.0, 0.0]).raised == [1]
    g.forget(1)  # the verdict
    seen = g.check([15.0, 16.0, 30.0], length_mm=l - [0.0, 60.0, 0.0])
    assert seen.raised == [] and seen.suspect == []


def test_a_synergist_slack_for_a_moment_in_the_window_is_not_raised() -> None:
    """A slack wire taken up in a few millimetres stays quiet; so does one found working (c),
    and a muscle that winds far outside the window is the ordinary guard's."""
    g = RuptureGuard.for_control(SPEC.control, settle_frames=50)
    l = np.array([100.0, 120.0, 90.0])
    g.settle()
    for k in range(15):  # #1 slack, wound in 8 mm, then taut
        g.check([15.0, 16.0, 0.5], length_mm=l - [0.0, 0.0, 0.5 * k])
    seen = [g.check([15.0, 16.0, 30.0], length_mm=l - [0.0, 0.0, 8.0]) for _ in range(60)]
    assert not any(s.raised or s.suspect for s in seen)
    # wound far but found working before the window ends: not raised
    g.settle()
    for k in range(20):
        g.check([0.0, 16.0, 30.0], length_mm=l - [3.0 * (k + 1), 0.0, 0.0])
    g.clear(0)
    seen = [g.check([15.0, 16.0, 30.0], length_mm=l - [60.0, 0.0, 0.0]) for _ in range(40)]
    assert not any(s.raised for s in seen)
    # a settle measures the wind anew: a re-zeroed encoder of a low muscle is no wind-in
    g = RuptureGuard.for_control(SPEC.control, settle_frames=50)
    for _ in range(3):
        g.check([15.0, 0.0, 30.0], length_mm=l)
    g.settle()
    seen = [g.check([15.0, 0.0, 30.0], length_mm=l - [0.0, 57.0, 0.0]) for _ in range(51)]
    assert not any(s.raised for s in seen[:50])
    assert seen[50].raised == [1], "low all through: raised when the window ends, as before"
    assert 1 not in g.pending, "raised for its low tension, not for a wind-in"


def test_with_routes_the_joints_motion_is_not_wind_in() -> None:
    """A flexor slack while the elbow flexes: its reading falls with its route (taken up as the
    joint moves), which is no wind-in; a wire end off with the joint still winds its slack."""
    from robot.geometry import GeometricModel

    g = RuptureGuard.for_robot(SPEC, settle_frames=100)
    route = GeometricModel(SPEC).route_lengths_mm
    theta = np.linspace(0.5, 1.5, 40)[:, None]  # flexing 1 rad: #1's route shortens
    l = route(theta) - 20.0
    assert l[0, 0] - l[-1, 0] > 2 * g.wind_mm, "the route alone shortens far past wind_mm"
    g.settle()
    for k in range(40):
        g.check([0.0, 16.0, 30.0], length_mm=l[k] + [1.0, 0.0, 0.0], theta_rad=theta[k])
    assert g.wound == set()
    raw = RuptureGuard.for_control(SPEC.control, settle_frames=100)  # no routes: counted
    raw.settle()
    for k in range(40):
        raw.check([0.0, 16.0, 30.0], length_mm=l[k], theta_rad=theta[k])
    assert raw.wound == {0}
    # the elbow still, #2 winds 57 mm in
    g.settle()
    for k in range(20):
        g.check([15.0, 0.0, 30.0], length_mm=l[0] - [0.0, 3.0 * k, 0.0], theta_rad=theta[0])
    assert g.wound == {1}
    # a frame without a posture leaves the measure as it was
    g.check([15.0, 0.0, 30.0], length_mm=l[0] - [0.0, 200.0, 0.0])
    assert g.wound == {1}
