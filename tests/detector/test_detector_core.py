"""The detector core without a bus: samples, readiness, a flag pauses it, a new state resets it."""

from __future__ import annotations

import numpy as np

from rmae.model import RmaeModel
from rmae.params import DetectParams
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
        rep = core.on_frame(frame(SPEC, seq + k, theta=theta, f=f, l=10.0 * theta))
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
    rep = core.on_frame(bad)
    assert 2 in rep.flagged and 1 not in rep.flagged and 3 not in rep.flagged
    assert core.detail()["paused"]
    assert core.on_frame(bad).flagged == [], "paused until a verdict"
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


def _ready_core(params):
    m = RmaeModel.new(SPEC.name, SPEC.D, SPEC.M)
    m.version = 1
    core = DetectorCore(SPEC, params)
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
