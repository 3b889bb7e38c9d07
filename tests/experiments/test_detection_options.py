"""The detection command's choices, checked before anything starts: muscle/state pairs, the
conditions of a false-alarm run, and the CPU hog's processes."""

from __future__ import annotations

import os
import time

import pytest

from experiments.detection.conditions import cpu_hog
from experiments.detection.run import parse_cut, plan_cells, run_detection


def test_a_cut_names_a_muscle_and_a_kind():
    assert parse_cut("8:b") == (8, "b")
    assert parse_cut("9:motor_off") == (9, "motor_off")
    for bad in ("8", "8:c", "x:a", ":a", "8:"):
        with pytest.raises(ValueError, match="MUSCLE:KIND"):
            parse_cut(bad)


def test_cuts_pick_the_pairs_of_the_matrix():
    cells = plan_cells("arm5", True, "lockstep", None, ("8:b", "2:a"))
    assert [(c.muscle, c.kind, c.when) for c in cells] == [
        (m, k, w) for w in ("ready_1s", "warmup", "built") for m, k in ((8, "b"), (2, "a"))
    ]
    default = plan_cells("arm5", False, "realtime", ("built",))
    assert [(c.muscle, c.kind) for c in default] == [(9, "a"), (9, "motor_off"), (8, "b"), (2, "a")]
    assert {c.mode for c in default} == {"realtime"}
    # the paper's #8 case: its end taken off with the elbow bent
    assert [c.bend for c in default] == [{}, {}, {"E-p": 1.4}, {}]


def test_a_bent_cell_is_cut_only_once_its_joints_are_there():
    from experiments.detection.driver import DetectionDriver
    from schemas.robots import load_robot
    from tests.system.busutil import frame

    spec = load_robot("arm5")
    (cell,) = plan_cells("arm5", True, "lockstep", ("ready_1s",), ("8:b",))
    drv = DetectionDriver.__new__(DetectionDriver)  # the cut rule alone, no bus
    drv.spec, drv.last_frame, drv.phase = spec, None, "wait"
    assert not drv._bent(cell)
    e = spec.joint_names.index("E-p")
    theta = [0.0] * spec.D
    drv.last_frame = frame(spec, 1).model_copy(update={"theta_rad": theta})
    assert not drv._bent(cell)
    theta[e] = 1.45
    drv.last_frame = frame(spec, 2).model_copy(update={"theta_rad": theta})
    assert drv._bent(cell)


def test_a_bent_target_is_trimmed_by_the_error_the_joint_ended_the_last_one_with():
    from experiments.detection.driver import BEND_TRIM_MAX_RAD, DetectionDriver
    from schemas.robots import load_robot
    from tests.system.busutil import frame

    spec = load_robot("arm5")
    (cell,) = plan_cells("arm5", True, "lockstep", ("ready_1s",), ("8:b",))
    drv = DetectionDriver.__new__(DetectionDriver)  # the target rule alone, no bus
    drv.spec, drv.last_frame, drv.bend_trim, drv._bend_sent = spec, None, {}, False
    e = spec.joint_names.index("E-p")

    def at(angle: float) -> None:
        theta = [0.0] * spec.D
        theta[e] = angle
        drv.last_frame = frame(spec, 1).model_copy(update={"theta_rad": theta})

    at(0.2)  # the arm anywhere: the first bent target is the angle itself
    assert drv._bent_target(e, 1.4) == pytest.approx(1.4)
    drv._bend_sent = True
    at(1.2)  # it ended 0.2 rad short: the next asks for half of that more
    assert drv._bent_target(e, 1.4) == pytest.approx(1.5)
    at(1.3)  # still 0.1 short: the trim grows
    assert drv._bent_target(e, 1.4) == pytest.approx(1.55)
    at(1.4)  # there: the trim stays
    assert drv._bent_target(e, 1.4) == pytest.approx(1.55)
    for _ in range(20):  # a joint that never follows: the trim is bounded, the angle in range
        at(0.0)
        got = drv._bent_target(e, 1.4)
    assert drv.bend_trim[e] == pytest.approx(BEND_TRIM_MAX_RAD)
    lo, hi = spec.joint_ranges_rad()[e]
    assert lo <= got <= hi and got == pytest.approx(min(hi, 1.4 + BEND_TRIM_MAX_RAD))
    # while it waits, how near the joint came is kept for the report
    drv.phase = "wait"
    at(1.0)
    assert not drv._bent(cell) and cell.bend_closest_rad == pytest.approx(0.4)
    at(1.3)
    assert drv._bent(cell) and cell.bend_closest_rad == pytest.approx(0.1)


def test_a_cell_that_never_cut_says_how_near_its_bent_joints_came():
    from experiments.detection.report import _bend_note

    cell = {"bend": {"E-p": 1.4}, "bend_closest_rad": 0.31, "injected_t_s": None}
    assert _bend_note(cell) == " (its bent joints came within 0.31 rad of {'E-p': 1.4})"
    assert _bend_note({**cell, "injected_t_s": 12.0}) == ""
    assert _bend_note({"bend": {}, "bend_closest_rad": None, "injected_t_s": None}) == ""


def test_a_muscle_the_robot_lacks_is_named():
    with pytest.raises(ValueError, match=r"elbow1 has muscles \[1, 2, 3\], not \[9\]"):
        plan_cells("elbow1", True, "lockstep", None, ("9:a",))


def test_hidden_effects_run_intact_only(tmp_path):
    with pytest.raises(ValueError, match="intact only"):
        run_detection("elbow1", tmp_path, hidden_effects=True, echo=lambda *_: None)
    assert not any(tmp_path.iterdir()), "nothing started"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_the_cpu_hog_runs_busy_processes_and_ends_them():
    with cpu_hog(2) as pids:
        assert len(pids) == 2 and all(_alive(p) for p in pids)
        time.sleep(0.3)
        with open(f"/proc/{pids[0]}/stat") as f:
            utime = int(f.read().rsplit(")", 1)[1].split()[11])
        assert utime > 0, "the hog burns CPU"
    assert not any(_alive(p) for p in pids)
    with pytest.raises(ValueError, match="at least one"), cpu_hog(0):
        pass


def test_a_cut_time_after_a_repair_needs_a_cell_before_it():
    cells = plan_cells("elbow1", True, "lockstep", ("ready_1s", "settling"), ("2:b",))
    assert [c.when for c in cells] == ["ready_1s", "settling"]
    with pytest.raises(ValueError, match="follows a repair"):
        plan_cells("elbow1", True, "lockstep", ("settling",))
    with pytest.raises(ValueError, match="unknown cut times"):
        plan_cells("elbow1", True, "lockstep", ("later",))


def test_the_report_tables_the_false_alarm_runs_and_the_slack_after_repairs():
    from experiments.detection.report import _markdown

    run = {"robot": "arm5", "minutes": 10.0, "mode": "realtime", "hidden_effects": False,
           "cpu_hog": True, "alarms": 2, "cleared_c": 2, "false_verdicts": 0}  # fmt: skip
    ev = {"after": "repair", "cell": 0, "muscle": 8, "t_s": 9.0, "low_until_s": {"7": 1.25}}
    doc = {"robot": "arm5", "quick": False, "plant_s": 600.0, "wall_s": 610.0, "cells": [],
           "guard": {"low_frac_of_f_bias": 0.2, "alarm_frames": 10}, "false_alarm_runs": [run],
           "settle_events": [ev]}  # fmt: skip
    text = "\n".join(_markdown(doc))
    assert "| arm5 | 10.0 | realtime | no | yes | 2 | 2 | 0 |" in text
    assert "| repair | 1 | #8 | #7: 1.25 |" in text
    assert "cuts.png" not in text, "no figure without cells"
