"""The learner core without a bus: sampling, updates with growing versions, pause and reset."""

from __future__ import annotations

import numpy as np

from rmae.model import RmaeModel
from schemas.messages import AnomalyReport, JointTarget
from schemas.robots import load_robot
from services.learner.core import LearnerCore
from tests.system.busutil import frame, rupture

SPEC = load_robot("elbow1")


def _core(**kw) -> LearnerCore:
    core = LearnerCore(SPEC, **kw)
    m = RmaeModel.new(SPEC.name, SPEC.D, SPEC.M)
    m.version = 1
    core.set_model(m)
    return core


def _report(
    seq: int, flagged: list[int] | None = None, d: list[float] | None = None
) -> AnomalyReport:
    d = d if d is not None else [50.0 if flagged else 0.0] * SPEC.M
    return AnomalyReport(
        answers_seq=seq, t_ns=seq * 10_000_000, d=d, flagged=flagged or [], threshold=30.0
    )


def _hold(core: LearnerCore, seq: int, theta: float, f: float, n: int = 25) -> int:
    """``n`` still frames at one posture; returns the next seq."""
    for _ in range(n):
        core.on_frame(frame(SPEC, seq, theta=theta, f=f))
        seq += 1
    return seq


def test_updates_pause_and_reset():
    core = _core()
    seq, versions = 0, []
    for k in range(14):
        for _ in range(25):
            if core.on_frame(frame(SPEC, seq, theta=0.2 + 0.15 * k, f=20.0 + k)):
                versions.append(core.model.version)
            if core.on_anomaly(_report(seq)):  # the detector answers every frame
                versions.append(core.model.version)
            seq += 1
    assert core.detail()["n_samples"] == 14
    assert versions == list(range(2, 2 + len(versions))) and len(versions) == 14 - 10
    core.on_anomaly(_report(seq, flagged=[2]))
    assert core.detail()["paused"]
    assert not any(core.on_frame(frame(SPEC, seq + i, theta=2.3, f=90.0)) for i in range(30))
    assert core.on_rupture(rupture(SPEC, 1, broken=2))
    d = core.detail()
    assert not d["paused"] and d["n_samples"] == 0 and d["rupture_aware"]
    for k in range(3):
        seq = _hold(core, seq, theta=0.4 + 0.3 * k, f=25.0)
        core.on_anomaly(_report(seq - 1))
    assert core.detail()["n_samples"] == 3
    # #2 repaired: the samples of the cut robot go, and learning is r-free again
    assert core.on_rupture(rupture(SPEC, 2))
    d = core.detail()
    assert d["n_samples"] == 0 and not d["rupture_aware"] and d["resets"] == 2


def test_a_sample_waits_for_its_frame_s_report():
    now = [0.0]
    core = _core(clock=lambda: now[0])
    seq = _hold(core, 0, theta=0.5, f=20.0)
    assert core.detail()["samples_waiting"] == 1 and core.detail()["n_samples"] == 0
    core.on_anomaly(_report(3))  # a clean report on an earlier frame vouches for nothing later
    assert core.detail()["n_samples"] == 0
    core.on_anomaly(_report(seq - 1))
    assert core.detail()["n_samples"] == 1 and core.detail()["samples_waiting"] == 0
    # the report came first (the detector ran ahead): the sample is stored with its frame
    core.on_anomaly(_report(seq + 40))
    seq = _hold(core, seq, theta=0.9, f=20.0)
    assert core.detail()["n_samples"] == 2
    # the next posture's frame is flagged: its waiting sample is dropped, learning pauses
    seq = _hold(core, seq, theta=1.3, f=20.0)
    assert core.detail()["samples_waiting"] == 1
    core.on_anomaly(_report(seq - 1, flagged=[2]))
    d = core.detail()
    assert d["paused"] and d["n_samples"] == 2 and d["samples_waiting"] == 0
    assert d["samples_dropped"] == 1
    # no report at all (no detector): after check_wait_s the sample is stored unchecked
    core.on_rupture(rupture(SPEC, 1))
    seq = _hold(core, seq, theta=1.8, f=20.0)
    assert core.detail()["samples_waiting"] == 1
    now[0] = 4.9
    core.on_frame(frame(SPEC, seq, theta=1.8, f=20.0))
    assert core.detail()["n_samples"] == 2
    now[0] = 5.1
    core.on_frame(frame(SPEC, seq + 1, theta=1.8, f=20.0))
    d = core.detail()
    assert d["n_samples"] == 3 and d["samples_unchecked"] == 1 and d["samples_waiting"] == 0


def test_a_sample_over_the_detectors_gate_is_not_learned():
    core = _core()
    seq = _hold(core, 0, theta=0.5, f=20.0)
    assert core.detail()["samples_waiting"] == 1
    taken = core.pending[0][0]  # the frame the sample was picked from
    # clean (every d under C = 30) but #2 over the gate 0.5 · C: the sample of that frame goes
    core.on_anomaly(_report(taken, d=[3.0, 22.0, 2.0]))
    d = core.detail()
    assert d["n_samples"] == 0 and d["samples_waiting"] == 0 and d["samples_gated"] == 1
    assert not d["paused"]  # not an alarm: learning goes on
    # the same when the report comes before its frame's sample is picked
    for k in range(25):
        core.on_anomaly(_report(seq + k, d=[16.0, 2.0, 2.0]))
    seq = _hold(core, seq, theta=0.9, f=20.0)
    assert core.detail()["n_samples"] == 0 and core.detail()["samples_gated"] == 2
    # under the gate: learned
    seq = _hold(core, seq, theta=1.3, f=20.0)
    core.on_anomaly(_report(core.pending[0][0], d=[14.0, 14.0, 14.0]))
    assert core.detail()["n_samples"] == 1
    # a ruptured muscle's d does not gate: it describes the robot before the break
    core.on_rupture(rupture(SPEC, 1, broken=2))
    seq = _hold(core, seq, theta=1.7, f=20.0)
    core.on_anomaly(_report(core.pending[0][0], d=[2.0, 80.0, 2.0]))
    assert core.detail()["n_samples"] == 1  # the store was reset by the rupture; this one is in
    # no gate: every clean sample is learned
    open_core = _core(gate_frac=None)
    _hold(open_core, 0, theta=0.5, f=20.0)
    open_core.on_anomaly(_report(open_core.pending[0][0], d=[3.0, 29.0, 2.0]))
    assert open_core.detail()["n_samples"] == 1


def test_check_wait_zero_stores_at_once():
    core = _core(check_wait_s=0.0)
    _hold(core, 0, theta=0.5, f=20.0)
    assert core.detail()["n_samples"] == 1 and core.detail()["samples_unchecked"] == 1


def test_evaluation_targets_hold_learning_off():
    core = _core(check_wait_s=0.0)
    core.on_target(JointTarget(seq=1, t_ns=0, theta_ref_rad=[1.0], source="evaluation"))
    core.on_target(JointTarget(seq=2, t_ns=10_000_000_000, theta_ref_rad=[1.0]))
    for k in range(30):
        core.on_frame(frame(SPEC, k, theta=1.0, f=30.0))
    assert core.detail()["n_samples"] == 0 and core.counts["evaluation_frames"] == 30
    for k in range(1000, 1030):  # after t = 10 s the next target allows learning again
        core.on_frame(frame(SPEC, k, theta=1.0, f=30.0))
    assert core.detail()["n_samples"] == 1


def test_anchor_params_take_the_description_s_calibration_state():
    from services.learner.service import anchor_params

    theta, l_cal = SPEC.calibration_state()
    p = anchor_params(SPEC, "calibration")
    assert p == {"anchor": "calibration", "anchor_theta_rad": theta, "anchor_l_mm": l_cal}
    assert anchor_params(SPEC, "zero") == {"anchor": "zero"}
    bare = SPEC.model_copy(update={"nominal_theta_rad": None})
    assert anchor_params(bare, "calibration") == {"anchor": "none"}


def test_a_frame_the_detector_calls_suspect_is_not_learned():
    """A clean report that names a suspect muscle (the guard saw its tension collapse) drops the
    sample of its own frame: the store never learns a frame of a possibly broken robot."""
    core = _core()
    _hold(core, 0, theta=0.5, f=20.0)
    taken = core.pending[0][0]
    clean = _report(taken)
    core.on_anomaly(clean.model_copy(update={"suspect": [2]}))
    d = core.detail()
    assert d["n_samples"] == 0 and d["samples_waiting"] == 0 and d["samples_gated"] == 1
    assert not d["paused"]


def test_the_sample_store_is_published_when_it_changes_and_taken_back_after_a_restart():
    from bus.core import answers
    from schemas.messages import LearnerSamples

    def published(answer) -> list[LearnerSamples]:
        return [m for m in answers(answer) if isinstance(m, LearnerSamples)]

    core = LearnerCore(SPEC)
    m = RmaeModel.new(SPEC.name, SPEC.D, SPEC.M)
    m.version = 1
    core.install(m, "initial", 0)
    assert core.on_rupture(rupture(SPEC, 0))
    seq, stores = 0, []
    for k in range(3):
        for _ in range(25):
            stores += published(core.on_frame(frame(SPEC, seq, theta=0.2 + 0.3 * k, f=20.0)))
            stores += published(core.on_anomaly(_report(seq)))
            seq += 1
    # the (empty) store under the first rupture state, then one per stored sample, each the
    # whole store at the time
    assert [len(s.theta_rad) for s in stores] == [0, 1, 2, 3]
    last = stores[-1]
    assert last.rupture_version == 0 and last.model_version == core.model_version
    np.testing.assert_allclose([r[0] for r in last.theta_rad], [0.2, 0.5, 0.8], atol=1e-5)
    # a learner started anew takes it back once it has a model and the rupture state
    fresh = LearnerCore(SPEC)
    assert fresh.adopt_samples(last)
    assert fresh.detail()["n_samples"] == 0  # nothing to put it in yet
    fresh.install(RmaeModel.new(SPEC.name, SPEC.D, SPEC.M), "online", 0)
    assert fresh.on_rupture(rupture(SPEC, 0))
    assert fresh.detail()["n_samples"] == 3 and fresh.counts["stored_samples_loaded"] == 1
    np.testing.assert_allclose(fresh.learner.samples()[1], core.learner.samples()[1], atol=1e-4)
    # a store of another robot state is refused
    other = LearnerCore(SPEC)
    assert other.on_rupture(rupture(SPEC, 1, broken=2))
    assert not other.adopt_samples(last)
    # a rupture's reset publishes the empty store with the new version
    assert core.on_rupture(rupture(SPEC, 1, broken=2))
    after = published(core.on_frame(frame(SPEC, seq, theta=0.5, f=20.0)))
    assert len(after) == 1 and after[0].theta_rad == [] and after[0].rupture_version == 1


def test_a_still_frame_with_an_intact_muscle_under_the_guard_floor_gives_no_sample():
    """Checked or not: a sample stored unchecked (no report within check_wait_s, e.g. while
    the detector restarts) must not be a frame of a cut muscle either."""
    from tests.system.busutil import frame as make_frame

    for verify, stored in ((True, 0), (False, 1)):
        core = _core(check_wait_s=0.0, verify=verify)
        assert core.f_low_n == 0.2 * SPEC.control.f_bias_n
        for seq in range(25):  # still, #2 slack at 0 N
            f = make_frame(SPEC, seq, theta=0.5, f=20.0)
            core.on_frame(f.model_copy(update={"tension_n": [20.0, 0.0, 20.0]}))
        d = core.detail()
        assert d["n_samples"] == stored, verify
        assert d.get("samples_suspect", 0) == (1 - stored), verify
    # a muscle known to be ruptured (r_j = 0) is not watched: the others' samples are taken
    core = _core(check_wait_s=0.0)
    assert core.on_rupture(rupture(SPEC, 1, broken=2))
    for seq in range(25):
        f = make_frame(SPEC, seq, theta=0.5, f=20.0)
        core.on_frame(f.model_copy(update={"tension_n": [20.0, 0.0, 20.0]}))
    assert core.detail()["n_samples"] == 1


def test_a_new_rupture_state_that_changes_nothing_republishes_the_store_under_its_version():
    """A (c) after an (a) bumps the version without changing the robot: the store is kept, and
    published again tagged with the new version (a restarted learner is served only a store of
    the current rupture state)."""
    from bus.core import answers
    from schemas.messages import LearnerSamples

    core = LearnerCore(SPEC, check_wait_s=0.0)
    core.install(RmaeModel.new(SPEC.name, SPEC.D, SPEC.M), "initial", 0)
    assert core.on_rupture(rupture(SPEC, 0))
    seq = _hold(core, 0, theta=0.5, f=20.0)
    assert core.learner.n_samples == 1
    same = rupture(SPEC, 0).model_copy(update={"version": 1})
    assert core.on_rupture(same)
    out = [
        m
        for m in answers(core.on_frame(frame(SPEC, seq, theta=0.5)))
        if isinstance(m, LearnerSamples)
    ]
    assert len(out) == 1 and out[0].rupture_version == 1 and len(out[0].theta_rad) == 1


def test_a_kept_store_that_arrives_after_new_samples_joins_them():
    """A learner restarted during an update took a sample before its kept store was loaded;
    the kept samples must not be dropped for it (30 were, in a kill matrix run)."""
    old = LearnerCore(SPEC, check_wait_s=0.0)
    old.install(RmaeModel.new(SPEC.name, SPEC.D, SPEC.M), "initial", 0)
    assert old.on_rupture(rupture(SPEC, 0))
    seq = _hold(old, 0, theta=0.3, f=20.0)
    seq = _hold(old, seq, theta=0.9, f=20.0)
    assert old.learner.n_samples == 2
    th, f, l = old.learner.samples()
    from schemas.messages import LearnerSamples

    kept = LearnerSamples(t_ns=1, model_version=1, rupture_version=0, theta_rad=th.tolist(),
                          tension_n=f.tolist(), length_mm=l.tolist())  # fmt: skip
    new = LearnerCore(SPEC, check_wait_s=0.0)
    new.install(RmaeModel.new(SPEC.name, SPEC.D, SPEC.M), "online", 0)
    assert new.on_rupture(rupture(SPEC, 0))
    _hold(new, 0, theta=1.5, f=20.0)  # its own first sample
    assert new.learner.n_samples == 1
    assert new.adopt_samples(kept)
    assert new.learner.n_samples == 3 and new.counts["stored_samples_loaded"] == 1


def test_a_restarted_learner_publishes_no_store_before_it_took_back_the_kept_one():
    """The model-store keeps the latest store it gets: a store published by a restarted learner
    before it asked for the kept one (the latched rupture state's republish, a new sample)
    replaced the kept store, and the kill matrix lost 13–30 samples on a learner kill."""
    from bus.core import answers
    from schemas.messages import LearnerSamples

    def published(answer) -> list[LearnerSamples]:
        return [m for m in answers(answer) if isinstance(m, LearnerSamples)]

    old = LearnerCore(SPEC, check_wait_s=0.0)
    old.install(RmaeModel.new(SPEC.name, SPEC.D, SPEC.M), "initial", 0)
    assert old.on_rupture(rupture(SPEC, 0))
    seq = _hold(old, 0, theta=0.3, f=20.0)
    seq = _hold(old, seq, theta=0.9, f=20.0)
    th, f, l = old.learner.samples()
    kept = LearnerSamples(t_ns=1, model_version=1, rupture_version=0, theta_rad=th.tolist(),
                          tension_n=f.tolist(), length_mm=l.tolist())  # fmt: skip

    new = LearnerCore(SPEC, check_wait_s=0.0)
    new.hold_samples()
    new.install(RmaeModel.new(SPEC.name, SPEC.D, SPEC.M), "online", 0)
    assert new.on_rupture(rupture(SPEC, 0))
    out = []
    for s in range(25):  # its own first sample, taken before the kept store came
        out += published(new.on_frame(frame(SPEC, s, theta=1.5, f=20.0)))
    assert new.learner.n_samples == 1 and out == [] and new.detail()["samples_held"]
    assert new.adopt_samples(kept)
    new.release_samples()
    out = published(new.on_frame(frame(SPEC, 25, theta=1.5, f=20.0)))
    assert len(out) == 1 and not new.samples_held
    # the whole store: the kept samples first (the older), then its own
    np.testing.assert_allclose([r[0] for r in out[0].theta_rad], [0.3, 0.9, 1.5], atol=1e-5)

    # nothing kept (the model-store answered none, or no answer in time): released, and the
    # store held back meanwhile is published on the next frame
    lone = LearnerCore(SPEC, check_wait_s=0.0)
    lone.hold_samples()
    lone.install(RmaeModel.new(SPEC.name, SPEC.D, SPEC.M), "online", 0)
    assert lone.on_rupture(rupture(SPEC, 0))
    assert published(lone.on_frame(frame(SPEC, 0, theta=0.5))) == []
    lone.release_samples()
    out = published(lone.on_frame(frame(SPEC, 1, theta=0.5)))
    assert len(out) == 1 and out[0].theta_rad == []

    # a kept store of another robot state is refused, and releases the hold at once
    other = LearnerCore(SPEC)
    other.hold_samples()
    assert other.on_rupture(rupture(SPEC, 1, broken=2))
    assert not other.adopt_samples(kept) and not other.samples_held
