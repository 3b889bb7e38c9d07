"""The detector core without a bus: samples, readiness, a flag pauses it, a new state resets it."""

from __future__ import annotations

import numpy as np

from rmae.model import RmaeModel
from rmae.params import DetectParams
from robot.guard import RuptureGuard
from schemas.messages import AnomalyReport
from schemas.robots import load_robot
from services.detector.core import DetectorCore
from tests.system.busutil import frame, rupture

SPEC = load_robot("elbow1")


def _core():
    m = RmaeModel.new(SPEC.name, SPEC.D, SPEC.M)
    m.version = 1
    core = DetectorCore(SPEC, DetectParams(n_data=5, min_samples=5))
    core.on_model(m)
    return core


def _rest(core, seq, theta, f, n=25):
    """n frames at rest at one posture: the online rule takes one sample."""
    for k in range(n):
        rep = core.on_frame(frame(SPEC, seq + k, theta=theta, f=f, l=10.0 * theta))[0]
    return rep


def test_ready_after_samples_then_flags_one_muscle_and_pauses():
    core = _core()
    rng = np.random.default_rng(0)
    seq = 0
    for th in np.linspace(0.3, 2.0, 6):
        rep = _rest(core, seq, float(th), 30.0 + float(rng.uniform(0, 5)))
        seq += 25
    assert core.detail()["ready"] and rep.flagged == []
    bad = frame(SPEC, seq, theta=1.0, f=30.0, l=10.0)
    bad = bad.model_copy(update={"tension_n": [30.0, 0.0, 30.0], "length_mm": [10.0, -300.0, 10.0]})
    rep = core.on_frame(bad)[0]
    assert 2 in rep.flagged and 1 not in rep.flagged and 3 not in rep.flagged
    assert core.detail()["paused"]
    assert core.on_frame(bad)[0].flagged == [], "paused until a verdict"
    assert core.on_rupture(rupture(SPEC, 1, broken=2))
    assert not core.detail()["paused"] and core.detail()["n_samples"] == 0


def test_a_repair_drops_the_samples_of_the_broken_robot():
    core = _ready_core(DetectParams(n_data=6, min_samples=6))
    core.on_rupture(rupture(SPEC, 1))  # a (c) verdict: the same robot, the samples stay
    kept = core.detail()["n_samples"]
    assert kept > 0
    core.on_rupture(rupture(SPEC, 2, broken=2))
    seq = 1000
    for k, th in enumerate(np.linspace(0.3, 2.0, 6)):
        _rest(core, seq + 25 * k, float(th), 30.0 + k)
    assert core.detail()["n_samples"] > 0
    # #2 repaired: every sample describes the cut muscle, so the anomaly model starts again
    assert core.on_rupture(rupture(SPEC, 3))
    assert core.detail()["n_samples"] == 0 and not core.detail()["ready"]


def _ready_core(params, **kw):
    m = RmaeModel.new(SPEC.name, SPEC.D, SPEC.M)
    m.version = 1
    core = DetectorCore(SPEC, params, **kw)
    core.on_model(m)
    for k, th in enumerate(np.linspace(0.3, 2.0, 6)):
        _rest(core, 25 * k, float(th), 30.0 + k)
    assert core.detail()["ready"]
    return core


def _bad_rest(core, seq=1000, n=25):
    """At rest with #2's reading 40 mm off: one sample's worth of frames."""
    for k in range(n):
        fr = frame(SPEC, seq + k, theta=2.5, f=40.0, l=25.0)
        core.on_frame(fr.model_copy(update={"length_mm": [25.0, -15.0, 25.0]}))


def test_a_sample_too_anomalous_is_not_absorbed():
    """A broken robot's sample under C must not inflate Σ until the rupture can never be seen."""
    probe = _ready_core(DetectParams(n_data=10, min_samples=5, c_thre=1e9, gate_frac=None))
    d_bad = float(probe.detector.distances([40.0, 40.0, 40.0], [25.0, -15.0, 25.0]).max())
    c = 4.0 * d_bad  # never flags; the gate (c / 8) sits under the bad sample
    gated = _ready_core(DetectParams(n_data=10, min_samples=5, c_thre=c, gate_frac=0.125))
    taken = _ready_core(DetectParams(n_data=10, min_samples=5, c_thre=c, gate_frac=None))
    n0 = gated.detail()["n_samples"]
    assert taken.detail()["n_samples"] == n0
    _bad_rest(gated)
    _bad_rest(taken)
    assert gated.detail()["n_samples"] == n0 and gated.detail()["samples_gated"] == 1
    assert taken.detail()["n_samples"] == n0 + 1, "without the gate the paper's rule takes it"


# --------------------------------------------------------------------- never blind


def _reports(core, frames):
    return [next(m for m in core.on_frame(fr) if isinstance(m, AnomalyReport)) for fr in frames]


def test_the_guard_raises_a_cut_before_there_is_any_model():
    core = DetectorCore(SPEC, DetectParams(n_data=5, min_samples=5))
    intact = _reports(core, [frame(SPEC, k, theta=1.0, f=20.0) for k in range(20)])
    assert all(r.flagged == [] and r.suspect == [] and not r.model_ready for r in intact)
    cut = [
        frame(SPEC, 20 + k, theta=1.0, f=20.0).model_copy(update={"tension_n": [20.0, 0.0, 20.0]})
        for k in range(12)
    ]
    reps = _reports(core, cut)
    assert reps[0].suspect == [2] and reps[0].flagged == []
    first = next(r for r in reps if r.flagged)
    assert first.flagged == [2] and first.guard == [2] and first.raised_by(2) == "guard"
    assert first.answers_seq - cut[0].seq == 9, "raised on the 10th frame under the floor"
    assert core.detail()["guard_flags"] == 1


def test_a_suspect_frame_never_enters_the_window():
    # neither the model nor the guard raises: the frames stay suspect, and the rule picks them
    slow = RuptureGuard.for_control(SPEC.control, alarm_frames=10_000)
    core = _ready_core(DetectParams(n_data=50, min_samples=5, c_thre=1e6), guard=slow)
    n = core.detail()["n_samples"]
    low = [
        frame(SPEC, 2000 + k, theta=1.9, f=40.0).model_copy(update={"tension_n": [40.0, 1.0, 40.0]})
        for k in range(25)
    ]
    reps = _reports(core, low)
    assert core.detail()["n_samples"] == n and core.detail()["samples_suspect"] >= 1
    assert all(2 in r.suspect for r in reps)


def test_a_muscle_found_working_is_muted_until_it_recovers():
    # no settling after the verdict here: this is about the muting alone
    unsettled = RuptureGuard.for_control(SPEC.control, settle_frames=0)
    core = DetectorCore(SPEC, DetectParams(n_data=5, min_samples=5), guard=unsettled)
    core.on_rupture(rupture(SPEC, 0))
    low = frame(SPEC, 1, f=20.0).model_copy(update={"tension_n": [20.0, 0.0, 20.0]})
    assert _reports(core, [low] * 10)[-1].flagged == [2]
    cleared = rupture(SPEC, 1).model_copy(update={"states": ["intact", "c", "intact"]})
    assert core.on_rupture(cleared)
    assert _reports(core, [low] * 20)[-1].flagged == [], "the verdict was (c): quiet"
    _reports(core, [frame(SPEC, 2, f=20.0)] * 10)  # its tension comes back
    assert _reports(core, [low] * 10)[-1].flagged == [2], "a new collapse is news"


def test_the_window_is_kept_and_adopted_by_a_restarted_detector():
    core = _ready_core(DetectParams(n_data=50, min_samples=5))
    core.on_rupture(rupture(SPEC, 3))
    for k, th in enumerate(np.linspace(0.4, 1.9, 6)):
        _rest(core, 3000 + 25 * k, float(th), 31.0 + k)
    kept = core.window(123)
    assert kept is not None and len(kept.tension_n) == core.detail()["n_samples"] >= 5
    assert kept.model_version == 1 and kept.rupture_version == 3
    again = DetectorCore(SPEC, DetectParams(n_data=50, min_samples=5))
    assert again.adopt(kept)  # before its model and rupture state: held until both are there
    m = RmaeModel.new(SPEC.name, SPEC.D, SPEC.M)
    m.version = 1
    again.on_model(m)
    assert not again.detail()["ready"]
    again.on_rupture(rupture(SPEC, 3))
    assert again.detail()["ready"] and again.detail()["stored_window_loaded"] == 1
    probe = frame(SPEC, 9000, theta=1.0, f=33.0)
    d_old, d_new = _reports(core, [probe])[0].d, _reports(again, [probe])[0].d
    assert np.allclose(d_old, d_new, rtol=1e-4, atol=1e-4)
    other = DetectorCore(SPEC, DetectParams(n_data=50, min_samples=5))
    other.on_rupture(rupture(SPEC, 4, broken=2))
    assert not other.adopt(kept), "a window of another robot state is refused"


def test_a_starting_detector_publishes_no_window_before_it_took_back_the_kept_one():
    """The model-store keeps the latest window it gets: one published by a restarted detector
    before its ask was answered would replace the kept window. Samples it took meanwhile are
    the newest: they follow the kept ones."""
    from schemas.messages import DetectorState

    def kept_of(answer):
        return [m for m in answer if isinstance(m, DetectorState)]

    core = _ready_core(DetectParams(n_data=50, min_samples=5))
    core.on_rupture(rupture(SPEC, 0))
    for k, th in enumerate(np.linspace(0.4, 1.9, 6)):
        _rest(core, 3000 + 25 * k, float(th), 31.0 + k)
    kept = core.window(123)
    assert kept is not None and kept.rupture_version == 0
    n_kept = len(kept.tension_n)
    again = DetectorCore(SPEC, DetectParams(n_data=50, min_samples=5))
    again.hold_window()
    m = RmaeModel.new(SPEC.name, SPEC.D, SPEC.M)
    m.version = 1
    again.on_model(m)
    again.on_rupture(rupture(SPEC, 0))
    out = []
    for k in range(25):  # its own first sample, before the kept window came
        out += kept_of(again.on_frame(frame(SPEC, 5000 + k, theta=2.2, f=44.0, l=22.0)))
    assert again.detail()["n_samples"] == 1 and out == []
    assert again.adopt(kept)
    again.release_window()
    assert again.detail()["n_samples"] == n_kept + 1
    out = kept_of(again.on_frame(frame(SPEC, 6000, theta=2.2, f=44.0, l=22.0)))
    assert len(out) == 1 and len(out[0].tension_n) == n_kept + 1
    assert out[0].tension_n[:n_kept] == kept.tension_n  # the kept ones first, its own last
    assert np.allclose(out[0].tension_n[-1], 44.0, atol=1e-3)
    # nothing kept: released, and the window it held back is published on the next frame
    lone = DetectorCore(SPEC, DetectParams(n_data=50, min_samples=5))
    lone.hold_window()
    lone.on_model(m)
    lone.on_rupture(rupture(SPEC, 0))
    held = []
    for k in range(25):
        held += kept_of(lone.on_frame(frame(SPEC, k, theta=0.7, f=30.0, l=7.0)))
    assert held == []
    lone.release_window()
    out = kept_of(lone.on_frame(frame(SPEC, 25, theta=0.7, f=30.0, l=7.0)))
    assert len(out) == 1 and len(out[0].tension_n) == 1


def _said(answer):
    return [m for m in answer if isinstance(m, AnomalyReport)]


def test_quiet_frames_fold_into_every_kth_report_and_an_unquiet_one_is_sent_at_once():
    core = DetectorCore(SPEC, DetectParams(n_data=5, min_samples=5), report_every=5)
    m = RmaeModel.new(SPEC.name, SPEC.D, SPEC.M)
    m.version = 1
    core.on_model(m)
    sent = [
        rep.answers_seq
        for k in range(1, 13)
        for rep in _said(core.on_frame(frame(SPEC, k, theta=1.0, f=30.0, l=10.0)))
    ]
    assert sent == [1, 6, 11], "the first, then one per 5 quiet frames"
    # a cut: every frame the guard watches is said at once, and the first quiet one after it
    cut = frame(SPEC, 13, theta=1.0, f=30.0, l=10.0)
    cut = cut.model_copy(update={"tension_n": [30.0, 0.0, 30.0]})
    assert [r.answers_seq for r in _said(core.on_frame(cut))] == [13]
    again = cut.model_copy(update={"seq": 14})
    assert _said(core.on_frame(again))[0].suspect == [2]
    back = [
        rep.answers_seq
        for k in range(15, 22)
        for rep in _said(core.on_frame(frame(SPEC, k, theta=1.0, f=30.0, l=10.0)))
    ]
    assert back[0] == 15 and back[1:] == [20]
    assert core.detail()["reports_folded"] > 0
