"""``rmae demo --gateway ros2``: the whole system through the ros2 backend and an emulated robot.

The robot is the ROS 2 driver emulator (MuJoCo twin) on its own rmw_zenoh router; the services
run compose's hw profile through the launcher. The rupture is made inside the emulator's twin,
so the gateway has no sim controls to be told with: detector and verifier find and classify it
from the robot's data alone.
"""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from cli.main import app
from tests.system.conftest import FAST_ENV, seed_store

pytestmark = pytest.mark.slow


def test_demo_through_the_ros2_backend(tmp_path, monkeypatch, elbow1_update):
    out = tmp_path / "demo"
    seed_store(out / "state", elbow1_update)  # the demo's model-store starts with this model
    for key, value in FAST_ENV.items():
        monkeypatch.setenv(key, value)
    res = CliRunner().invoke(app, ["demo", "--gateway", "ros2", "--out", str(out),
                                   "--learn-s", "20", "--relearn-s", "10"])  # fmt: skip
    log = (out / "services.log").read_text()
    assert res.exit_code == 0, res.output + log[-3000:]
    assert "gateway-hw" in log and "gateway-sim" not in log
    s = json.loads((out / "summary.json").read_text())
    rup = s["rupture"]
    assert rup["muscle"] == 2 and rup["injected"] == "a"
    assert rup["verdict"] == "a", s["timeline"]
    (inj,) = [e for e in s["timeline"] if e["event"] == "rupture_injected"]
    assert inj["detail"]["ok"] is True
    assert inj["t_s"] <= rup["detected_at_s"] <= rup["verified_at_s"]
    assert s["false_alarms_before_rupture"] == 0
    # every service reports the same, new rupture-state version (more than one when a working
    # muscle was flagged and verified (c) before the cut one)
    seen = set(s["rupture_state_version_seen"].values())
    assert len(seen) == 1 and min(seen) >= 1, s["rupture_state_version_seen"]
    assert set(s["rmse_control_rad"]) == {"before_rupture", "after_rupture", "after_relearning"}
    assert s["rmse_control_rad"]["after_rupture"] is not None
