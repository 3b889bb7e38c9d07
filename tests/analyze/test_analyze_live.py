"""Record a live run, replay it, and ``rmae analyze`` reproduces the detection times.

The live run (tests/analyze/live_run.py: gateway on the MuJoCo twin in lock-step, learner,
estimator, detector, a rupture of muscle #2 asked of the gateway) is recorded with the bus tap
``rmae record`` uses. Then:

1. ``rmae analyze`` on that recording re-runs estimator and detector offline; every live flag is
   found again within one frame, and no other.
2. The recording is replayed into a fresh bus through the gateway's ``replay`` backend while the
   same services run on it (learning, estimating, detecting as if live) and everything is
   recorded again; the replayed frames are the recorded ones, and ``rmae analyze`` on the second
   recording reproduces the detections of the services that ran on the replay.
"""

from __future__ import annotations

import json

import numpy as np
from typer.testing import CliRunner

from cli.main import app
from schemas import keys
from schemas.recording import BusReader
from tests.analyze.conftest import LIVE_DETECTOR
from tests.analyze.live_run import Plan, run_live


def _analyze(recording, out):
    res = CliRunner().invoke(
        app, ["analyze", str(recording), "--out", str(out), "--detector-params", LIVE_DETECTOR]
    )
    assert res.exit_code == 0, res.output
    return json.loads((out / "analysis.json").read_text()), res.output


def _live_flags(recording):
    return [
        (m.t_ns, tuple(m.flagged))
        for _, m in BusReader(recording).messages(keys.anomaly("elbow1"))
        if m.flagged
    ]


def test_analyze_reproduces_the_live_detections(live, tmp_path, elbow1):
    assert live.injected.get("ok") is True
    flags = _live_flags(live.recording)
    assert flags, "the live detector flagged the rupture"
    assert all(t >= live.injected["t_ns"] for t, _ in flags), "no flag before the rupture"
    summary, output = _analyze(live.recording, tmp_path / "a")
    cmp = summary["live"]
    assert cmp["live_detections"] == len(flags) == cmp["offline_detections"]
    assert cmp["within_one_frame"], cmp
    assert "flag at" in output
    for name in ("timeline.csv", "timeline.json", "d.png", "theta.png", "detector_params.json"):
        assert (tmp_path / "a" / name).stat().st_size > 0
    timeline = json.loads((tmp_path / "a" / "timeline.json").read_text())
    assert len(timeline["t_s"]) == summary["frames_processed"] > 500
    assert len(summary["models_used"]) >= 2, "the learner's online updates were applied"
    est = [e for e in timeline["theta_est_rad"] if e is not None]
    assert len(est) == summary["frames_processed"] and np.all(np.isfinite(est))
    # the live estimator's θ_est again, but for frames where it switched models a frame apart
    match = summary["live_estimates"]
    assert match["frames"] > 500 and match["agreeing_frames"] >= match["frames"] - 3, match


def test_replay_runs_the_services_on_the_log(live, endpoint, tmp_path, elbow1):
    recorded = [m for _, m in BusReader(live.recording).messages(keys.sensors("elbow1"))]
    again = tmp_path / "replayed.mcap"
    backend = {"kind": "replay", "path": str(live.recording), "rate_factor": None}
    plan = Plan(inject=False, end_t_ns=recorded[-1].t_ns)
    run_live(again, endpoint, elbow1, plan=plan, backend=backend)
    replayed = {m.t_ns: m for _, m in BusReader(again).messages(keys.sensors("elbow1"))}
    for f in recorded:
        got = replayed[f.t_ns]
        assert got.tension_n == f.tension_n and got.length_mm == f.length_mm
    flags = _live_flags(again)
    assert flags, "the detector running on the replay flagged the recorded rupture"
    summary, _ = _analyze(again, tmp_path / "b")
    assert summary["live"]["within_one_frame"], summary["live"]
