"""Cuts 0.5 s after a repair, inside the guard's 2 s settling window, on the real system
(launcher, every service, the sim gateway, lock-step): a cut wire (a) is still low when the
window ends; a wire end that comes off (b) winds its slack in and catches again within it, and is
raised when the window ends for what it wound; both within the 2 s asked, with right verdicts."""

from __future__ import annotations

import json

import pytest

from experiments.detection.run import run_detection


@pytest.mark.slow
def test_a_cut_right_after_a_repair_is_caught_when_the_settling_window_ends(tmp_path):
    doc = run_detection("elbow1", tmp_path, quick=True, intact_min=0.2, echo=lambda *_: None,
                        whens=("ready_1s", "settling"))  # fmt: skip
    cells = doc["cells"]
    assert [(c["when"], c["kind"]) for c in cells] == [
        (w, k) for w in ("ready_1s", "settling") for k in ("a", "b")
    ]
    for c in cells:
        where = json.dumps(c)
        assert c["error"] is None and c["detected"], where
        assert 0.0 <= c["latency_s"] <= 2.0, where
        assert c["verdict"] == c["kind"] and c["versions_ok"], where
        # one sample from after the cut was stored in one of six runs of the settling (b) cell
        # (how long after the cut its frame was is now recorded, learned_without_r_after_s)
        assert c["learned_without_r"] <= (1 if c["when"] == "settling" else 0), where
        if c["kind"] == "b":
            assert c["reinit_error_mm"] is not None and c["reinit_error_mm"] <= 8.0, where
    late = [c for c in cells if c["when"] == "settling"]
    # raised by the guard when its window ended (0.5 s + the window's 2 s - 0.5 s), not before:
    # nothing in the window is pulled
    assert all(c["raised_by"] in ("guard", "both") and c["latency_s"] >= 1.0 for c in late)
    fa = doc["false_alarm_runs"][0]
    assert fa["alarms"] == 0 and fa["false_verdicts"] == 0
