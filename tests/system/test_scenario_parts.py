"""The scenario's pure parts: the --rupture argument, the plan, the metrics, summary.json."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments.harness.metrics import ErrorBook, Margin, Timeline
from experiments.harness.plan import RuptureSpec, RuptureSpecError, build_plan
from experiments.harness.recorder import Series
from experiments.harness.report import metrics_text, write_outputs
from experiments.harness.summary import build_summary
from schemas.messages import AnomalyReport, Status
from schemas.robots import load_robot

SPEC = load_robot("elbow1")


def test_rupture_argument():
    assert RuptureSpec.parse("2:a@ready", SPEC) == RuptureSpec(2, "a", None, 60.0)
    assert RuptureSpec.parse("2:a", SPEC) == RuptureSpec(2, "a", None, 60.0, "random")
    assert RuptureSpec.parse("2:b@30.5:40", SPEC) == RuptureSpec(2, "b", 30.5, 40.0)
    assert RuptureSpec.parse("2:motor_off@5", SPEC).kind == "motor_off"
    for bad in ("2", "2:z", "x:a", "1:a", "2:a@soon", "2:motor"):
        with pytest.raises(RuptureSpecError):
            RuptureSpec.parse(bad, SPEC)
    assert RuptureSpec.parse("9:a", load_robot("arm5")).muscle == 9


def test_plan_phases_and_shared_evaluation_targets():
    plan = build_plan(SPEC, RuptureSpec(2, "a"), seed=3)
    names = [p.name for p in plan.phases]
    assert names == [
        "learn",
        "before_rupture",
        "rupture",
        "after_rupture",
        "relearn",
        "after_relearning",
    ]
    evals = [p.targets for p in plan.phases if p.name in ("before_rupture", "after_rupture")]
    assert evals[0] == evals[1] and len(evals[0]) == 5
    lo, hi = SPEC.joint_ranges_rad()[0]
    assert all(lo < t.theta_ref_rad[0] < hi for p in plan.phases for t in p.targets)
    timed = build_plan(SPEC, RuptureSpec(2, "a", at_s=30.0), seed=3)
    # learning fills the time before T_S less the evaluation (5 targets of 2.5 s; 3 s per
    # target), in whole targets, so that the evaluation ends before the cut
    assert len(timed.phases[0].targets) == (30.0 - 5 * 2.5) // 3.0
    # without T_S the cut comes at a seeded random moment: anywhere from 1 s of learning on
    cuts = {build_plan(SPEC, RuptureSpec(2, "a", when="random"), seed=s).rupture.at_s
            for s in range(20)}  # fmt: skip
    assert len(cuts) == 20 and all(5 * 2.5 + 1.0 <= c <= 5 * 2.5 + 40.0 for c in cuts)
    same = build_plan(SPEC, RuptureSpec(2, "a", when="random"), seed=3)
    assert same.rupture == build_plan(SPEC, RuptureSpec(2, "a", when="random"), seed=3).rupture
    assert same.phases[1].targets == plan.phases[1].targets  # the targets stay the seed's
    assert [p.name for p in build_plan(SPEC, None).phases] == ["learn", "before_rupture"]


def test_error_book():
    book = ErrorBook()
    book.frame(1, np.array([1.0]), "before_rupture")
    book.estimate(1, 0.01, np.array([1.1]))
    book.estimate(99, 0.02, np.array([5.0]))  # no such frame: ignored
    book.target_reached("before_rupture", np.array([1.0]), np.array([1.2]))
    assert book.rmse("est", ("before_rupture",))["before_rupture"] == pytest.approx(0.1)
    assert book.rmse("control", ("before_rupture", "after_rupture")) == {
        "before_rupture": pytest.approx(0.2),
        "after_rupture": None,
    }
    book.target_reached("before_rupture", np.array([1.0]), np.array([0.9]))
    assert book.per_target(("before_rupture", "after_rupture")) == {
        "before_rupture": [pytest.approx(0.2), pytest.approx(0.1)],
        "after_rupture": [],
    }


def test_margin_keeps_each_muscles_peak_around_the_rupture():
    m = Margin()
    assert m.as_dict()["d_peak_before_rupture"] is None  # no report yet: nothing to claim
    m.report(1.0, [1.0, 5.0, 2.0], 30.0, None)
    m.report(2.0, [3.0, 1.0, 2.5], 30.0, None)
    m.report(9.99, [50.0, 50.0, 50.0], 30.0, 10.0)  # before the cut: not "after"
    m.report(10.5, [2.0, 20.0, 1.0], 30.0, 10.0)
    m.report(19.0, [1.0, 31.0, 1.0], 30.0, 10.0)  # a late alarm: counted, however late

    def rep(d, flagged, guard=()):
        return AnomalyReport(
            answers_seq=1, t_ns=0, d=d, flagged=flagged, threshold=30.0, guard=list(guard)
        )

    m.alarm(rep([1.0, 31.0, 1.0], [2]))
    m.alarm(rep([5.0, 5.0, 5.0], [1], guard=[1]))  # only the first alarm is kept
    m.detected(9.0)
    m.detected(12.0)  # and the first detection
    out = m.as_dict()
    assert out["d_peak_before_rupture"] == [3.0, 5.0, 2.5]
    assert out["d_peak_after_rupture"] == [2.0, 31.0, 1.0]
    assert out["d_at_first_alarm"] == [1.0, 31.0, 1.0]
    assert out["threshold"] == 30.0 and out["detected_after_s"] == 9.0
    assert out["first_alarm_raised_by"] == {"2": "model"}


class _Record:
    robot = "elbow1"
    plan = build_plan(SPEC, RuptureSpec(2, "a"))
    verdict, detected_at_s, verified_at_s, false_alarms = "a", 50.0, 51.0, 0
    model_versions = [(0.0, 1, "initial"), (10.0, 2, "online"), (60.0, 3, "online")]

    def __init__(self):
        self.timeline = Timeline()
        self.timeline.add(1.0, "scenario", "start")
        self.book = ErrorBook()
        self.spec = SPEC
        self.margin = Margin()
        self.margin.report(10.0, [1.0, 4.5, 2.0], 30.0, None)
        self.margin.report(50.0, [3.0, 84.0, 2.5], 30.0, 49.9)
        self.margin.detected(0.1)

    def t_s(self, t_ns):
        return t_ns * 1e-9


def test_summary_has_exactly_the_documented_structure(tmp_path):
    learner = Status(service="learner", detail={"samples": 40, "samples_dropped": 2, "updates": 30})
    ctl = Status(service="controller", detail={"use_rupture": True, "tension_bound": "bias"})
    s = build_summary(_Record(), {"verifier": None, "learner": learner, "controller": ctl}, None)
    assert s["learner"] == {
        "samples": 40,
        "samples_unchecked": 0,
        "samples_dropped": 2,
        "samples_gated": 0,
        "samples_waiting": 0,
        "updates": 30,
        "resets": 0,
    }
    assert "40 samples learned after a clean anomaly report, 0 unchecked, 2 dropped" in (
        metrics_text(s)
    )
    assert "0 over the gate; 30 updates" in metrics_text(s)
    assert s["controller"] == {"use_rupture": True, "tension_bound": "bias"}
    assert "controller: with r, tension bound bias (plans kept at f_bias or more" in metrics_text(s)
    bare = build_summary(_Record(), {"learner": None}, None)
    assert bare["learner"] is None and bare["controller"] is None
    assert "controller:" not in metrics_text(bare)
    older = build_summary(_Record(), {"controller": Status(service="controller", detail={})}, None)
    assert "controller: r use not reported, tension bound None (not reported" in (
        metrics_text(older)
    )
    assert set(s) == {
        "robot",
        "rupture",
        "timeline",
        "rupture_state_version_seen",
        "rmse_control_rad",
        "rmse_est_rad",
        "control_errors_rad",  # beyond the structure: each target's error
        "eval_targets_rad",  # and those targets' θ_ref
        "false_alarms_before_rupture",
        "learner",  # beyond it too: the learner's sample counts
        "controller",  # and the controller's L_control (r-aware, tension bound)
        "detection",  # and the detection margin
    }
    assert s["detection"]["muscles"] == [1, 2, 3]
    assert "detection: #2's d reached 84.0 by the first alarm, C = 30 (alarm 0.10 s after" in (
        metrics_text(s)
    )
    s_missed = build_summary(_Record(), {}, None)
    s_missed["detection"]["detected_after_s"] = None
    assert "(no alarm)" in metrics_text(s_missed)
    assert "before the rupture every d stayed at or under 4.5" in metrics_text(s)
    assert set(s["rupture"]) == {"muscle", "injected", "verdict", "detected_at_s", "verified_at_s"}
    keys = {"before_rupture", "after_rupture", "after_relearning"}
    assert set(s["rmse_control_rad"]) == keys and set(s["rmse_est_rad"]) == keys
    assert all(set(e) == {"t_s", "service", "event", "detail"} for e in s["timeline"])
    assert [e["event"] for e in s["timeline"]] == ["start", "online_learning", "relearning"]
    write_outputs(tmp_path, s, Series(), {})
    assert json.loads((tmp_path / "summary.json").read_text()) == s
    assert (tmp_path / "report.md").exists()
    evals = next(p for p in _Record.plan.phases if p.name == "before_rupture").targets
    assert s["eval_targets_rad"] == [[round(x, 4) for x in t.theta_ref_rad] for t in evals]
    assert len(s["eval_targets_rad"]) == 5
    s["control_errors_rad"] = {"before_rupture": [0.01, 0.25], "after_rupture": [0.03]}
    s["eval_targets_rad"] = [[1.2345], [0.27]]
    write_outputs(tmp_path, s, Series(), {})
    md = (tmp_path / "report.md").read_text()
    assert "| phase | 1: θ_ref 1.23 | 2: θ_ref 0.27 |" in md
    assert "| before_rupture | 0.010 | 0.250 |" in md and "| after_rupture | 0.030 |  |" in md
    s["eval_targets_rad"] = []  # a summary without them numbers the targets
    write_outputs(tmp_path, s, Series(), {})
    assert "| phase | 1 | 2 |" in (tmp_path / "report.md").read_text()


class _Outbox:
    def __init__(self):
        self.sent = []

    def put(self, msg):
        self.sent.append(msg)


def test_targets_are_sent_ahead_and_errors_taken_at_their_ends():
    """Each target reaches the bus lead_s of plant time before it starts, so a scenario that
    runs behind the plant (its frames queued) still gives every target its whole motion."""
    from experiments.harness.driver import ScenarioDriver, ScenarioSettings
    from schemas.messages import SensorFrame

    plan = build_plan(SPEC, None, seed=2, learn_s=6.0, eval_targets=2)
    runner = ScenarioDriver(ScenarioSettings(robot="elbow1"), plan)
    runner.targets = _Outbox()
    runner.detector_ready = True
    sent_at = []
    for k in range(3000):  # 30 s of frames, 10 ms apart, θ standing at 1.0 rad
        n = len(runner.targets.sent)
        runner.on_frame(
            SensorFrame(
                robot="elbow1", seq=k, t_ns=k * 10_000_000, theta_rad=[1.0],
                tension_n=[20.0] * 3, length_mm=[0.0] * 3, source="sim",
            )
        )  # fmt: skip
        sent_at += [k * 0.01] * (len(runner.targets.sent) - n)
        if runner.done.is_set():
            break
    assert runner.done.is_set() and runner.error is None
    starts = [m.t_ns * 1e-9 for m in runner.targets.sent]
    assert len(starts) == 2 + 2 and starts[0] == 0.0
    # the first starts on arrival; every later one was sent lead_s before its start
    assert all(
        abs(s - a - runner.lead_s) < 0.011 for s, a in zip(starts[1:], sent_at[1:], strict=True)
    )
    durations = [t.move_s + t.rest_s for p in plan.phases for t in p.targets]
    np.testing.assert_allclose(np.diff(starts), durations[:-1], atol=0.011)
    assert [m.source for m in runner.targets.sent] == ["scenario"] * 2 + ["evaluation"] * 2
    # both evaluation targets were judged, at their ends, against θ = 1.0
    refs = [t.theta_ref_rad[0] for t in plan.phases[1].targets]
    errs = runner.record.book.per_target(("before_rupture",))["before_rupture"]
    np.testing.assert_allclose(errs, [abs(r - 1.0) for r in refs], atol=1e-5)


def test_event_names_that_would_overlap_stand_side_by_side():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from experiments.harness.report import _marks

    fig, ax = plt.subplots(figsize=(11, 3))
    ax.plot([0.0, 300.0], [0.0, 1.0])
    marks = [(171.6, "anomaly"), (171.5, "rupture_injected"), (100.0, "phase_x"), (174.0, "v")]
    _marks(ax, marks)
    xs = {t.get_text(): t.get_position()[0] for t in ax.texts}
    plt.close(fig)
    assert len(ax.lines) == 1 + 4  # a line per event
    assert xs["phase_x"] == 100.0 and xs["rupture_injected"] == 171.5  # alone or first: at t
    step = xs["anomaly"] - xs["rupture_injected"]
    assert step > 0.1 and xs["v"] >= xs["anomaly"] + step - 1e-9  # moved right, in order
