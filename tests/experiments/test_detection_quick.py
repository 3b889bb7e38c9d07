"""The detection matrix's quick variant on the real system (launcher, every service, the sim
gateway, lock-step): elbow1 #2 cut (a) and its end taken off (b), 1 s after the system is
ready, in the detector's warm-up and right after its model is built."""

from __future__ import annotations

import json

import pytest

from experiments.detection.run import run_detection


@pytest.mark.slow
def test_every_cut_is_caught_at_any_moment_and_nothing_intact_alarms(tmp_path):
    doc = run_detection("elbow1", tmp_path, quick=True, echo=lambda *_: None)
    cells = doc["cells"]
    assert [(c["when"], c["kind"]) for c in cells] == [
        (w, k) for w in ("ready_1s", "warmup", "built") for k in ("a", "b")
    ]
    for c in cells:
        where = json.dumps(c)
        assert c["error"] is None and c["detected"], where
        assert 0.0 <= c["latency_s"] <= 2.0, where
        assert c["verdict"] == c["kind"] and c["versions_ok"], where
        assert c["learned_without_r"] == 0, where
        assert c["raised_by"] in ("guard", "model", "both"), where
        if c["kind"] == "b":
            # the 5 mm is for the full matrix, whose model has learned through 30 min
            # intact; here it has learned for one, and its length estimate is coarser (one CI
            # run re-initialised to 5.07 mm; the reading it corrects was 57 mm off)
            assert c["reinit_error_mm"] is not None and c["reinit_error_mm"] <= 8.0, where
    warmup = [c for c in cells if c["when"] == "warmup"]
    assert all(c["detector_ready_at_cut"] is False for c in warmup), "cut before the model"
    fa = doc["false_alarm_runs"][0]
    assert fa["alarms"] == 0 and fa["false_verdicts"] == 0
    saved = json.loads((tmp_path / "detection.json").read_text())
    assert saved["cells"] == cells
    report = (tmp_path / "report.md").read_text().splitlines()
    assert sum(line.startswith("| #2 |") for line in report) == 6
    # every repair (6) and (b) verdict (3) is followed by a look for slack muscles
    assert [e["after"] for e in doc["settle_events"]].count("repair") == 6
    assert [e["after"] for e in doc["settle_events"]].count("b_verdict") == 3
    assert (tmp_path / "cuts.png").stat().st_size > 10_000
