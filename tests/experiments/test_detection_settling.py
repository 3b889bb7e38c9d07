"""A wire end that comes off 0.5 s after a repair, inside the guard's settling window, on the
real system (launcher, every service, the sim gateway, lock-step): it winds its slack in, the
guard raises it before the window ends, and the pull reads (b)."""

from __future__ import annotations

import json

import pytest

from experiments.detection.run import run_detection


@pytest.mark.slow
def test_a_cut_right_after_a_repair_is_caught_inside_the_settling_window(tmp_path):
    doc = run_detection("elbow1", tmp_path, quick=True, intact_min=0.2, echo=lambda *_: None,
                        whens=("ready_1s", "settling"), cuts=("2:b",))  # fmt: skip
    cells = doc["cells"]
    assert [c["when"] for c in cells] == ["ready_1s", "settling"]
    late = cells[1]
    where = json.dumps(late)
    assert late["error"] is None and late["detected"], where
    # the window is 2 s: raised by the wind-in rule, not once the window ended
    assert late["latency_s"] < 1.5 and late["raised_by"] in ("guard", "both"), where
    assert late["verdict"] == "b" and late["reinit_error_mm"] <= 5.0, where
    assert late["versions_ok"] and late["learned_without_r"] == 0, where
    # the synergists the repair and the (b) verdict left slack wound in far less than 30 mm
    wound = [w for e in doc["settle_events"] for w in e["wound_mm"].values()]
    assert all(w < 30.0 for w in wound), doc["settle_events"]
