"""The box task: its drop criterion on purpose-built hands, its schedule, and one short run on the
real system (launcher, every service, the sim gateway, lock-step) without verification."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from experiments.box import task
from experiments.box.report import build_doc, write_outputs
from experiments.box.run import run_once
from schemas.robots import load_robot

SPEC = load_robot("arm5")


def test_an_exact_hand_keeps_the_box_and_a_low_one_drops_it():
    hand = task.Hand(SPEC)
    edge = task.BOX_WIDTH_M * math.tan(math.radians(task.DROP_TILT_DEG))  # 7.05 cm
    for _, th in task.WAYPOINTS:
        plan = np.asarray(th)
        tilt, horiz = hand.errors(plan, plan)
        assert abs(tilt) < 1e-9 and horiz < 1e-9 and not task.dropped(tilt, horiz)
        # the hand held low, straight under its plan: the tilt alone drops the box
        p = hand.position(plan)
        for dz, drops in ((edge - 0.01, False), (edge + 0.01, True), (0.08, True)):
            tilt, horiz = task.box_errors(p - [0.0, 0.0, dz], p)
            assert horiz < 1e-12 and tilt == pytest.approx(-math.degrees(math.atan(dz / 0.4)))
            assert task.dropped(tilt, horiz) is drops
        # the shoulder 0.3 rad short of the plan: the hand low (and back) drops the box
        low = plan - np.array([0.3, 0.0, 0.0, 0.0, 0.0])
        tilt, horiz = hand.errors(low, plan)
        assert hand.position(low)[2] - p[2] < -edge and task.dropped(tilt, horiz)
    # high drops too; sideways, 1 mm inside keeps it and 1 mm beyond drops it
    assert task.dropped(task.tilt_deg(edge + 0.01), 0.0)
    assert not task.dropped(0.0, 0.049) and task.dropped(0.0, 0.051)


def test_the_schedule_cuts_at_rest_before_the_box_and_plans_the_hand_along_the_moves():
    s = task.build_schedule(SPEC, seed=3, learn_s=12.0, relearn_s=12.0)
    kinds = [e.kind for e in s.events]
    assert kinds == ["payload_on", "payload_off", "cut", "payload_on", "payload_off"]
    cut = s.events[2].t_s
    intact, after = s.windows
    assert intact.t_to_s <= cut < after.t_take_s
    # the cut comes at rest: the last target before it was sent a whole move earlier
    before = [tg for tg in s.targets if tg.t_s <= cut]
    assert cut - before[-1].t_s >= task.MOVE_S and before[-1].theta_rad == task.GRASP
    # the held window plans the hand from the grasp through every waypoint, loaded targets
    t0, a, b = after.moves[0]
    assert np.allclose(after.theta_plan(t0), task.GRASP)
    assert np.allclose(after.theta_plan(t0 + task.MOVE_S / 2), (a + b) / 2)
    assert np.allclose(after.theta_plan(after.t_to_s), task.WAYPOINTS[-1][1])
    held = [tg for tg in s.targets if after.t_take_s <= tg.t_s < after.t_to_s]
    assert held and all(tg.tau_nm is not None for tg in held)
    # the box's weight is in the planned load: more elbow torque than the bare arm's
    bare = task.GeometricModel(SPEC).tau_ref_nm(np.asarray(task.GRASP)[None, :])[0]
    assert held[0].tau_nm[3] > bare[3] + 3.0
    with pytest.raises(task.BoxTaskError):
        task.Hand(load_robot("elbow1"))


@pytest.mark.slow
def test_a_short_run_without_verification_learns_on_and_judges_the_box(tmp_path):
    phases = {"learn_s": 3.0, "relearn_s": 6.0}
    run = run_once(tmp_path / "run", 0, verify=False, quick=True, echo=lambda *_: None,
                   phases=phases)  # fmt: skip
    # r never sent: no rupture state past version 0, the guard's alarm on #9 unacted
    assert run["rupture_states"] == []
    alarms = [e for e in run["events"] if e["event"] == "alarm"]
    assert any(task.CUT_MUSCLE in e["flagged"] for e in alarms if e["t_s"] >= run["t_cut_s"])
    lrn = run["learner"]
    assert lrn["verify"] is False and lrn["pauses"] is None and lrn["reports_unacted"] > 0
    assert not lrn["rupture_aware"] and lrn["updates"] > 0
    # every box window judged by the criterion on its own worst frame
    for res in (run["intact"], run["after_cut"]):
        worst = res["max_tilt_deg"] > task.DROP_TILT_DEG or res["max_horizontal_cm"] > 5.0
        assert res["success"] is not worst
        assert (res["t_drop_s"] is None) is res["success"]
        assert [w["waypoint"] for w in res["waypoint_errors"]] == ["lift", "carry", "lower"]
    tilt = run["traces"]["tilt"]["box_after_cut"]
    assert tilt and max(abs(a) for _, a, _ in tilt) <= run["max_tilt_deg"] + 1e-6
    # the cut muscle after the cut: no tension, its motor wound in towards the over-wind stop
    cm = [e for e in run["traces"]["cut_muscle"] if e["t_s"] > run["t_cut_s"] + 2.0]
    assert cm and all(e["f_n"] < 3.0 for e in cm) and all("l_pred_mm" in e for e in cm)
    doc = build_doc([run], True, run["wall_s"], phases)
    write_outputs(tmp_path, doc, [run], render=False)
    saved = json.loads((tmp_path / "box.json").read_text())
    assert saved["summary"]["verify_off"]["runs"] == 1
    fields = {"seed", "verify", "success", "max_tilt_deg", "max_horizontal_cm", "t_drop_s"}
    assert set(saved["runs"][0]) >= fields | {"waypoint_errors"}
    assert (tmp_path / "tilt.png").stat().st_size > 5_000
