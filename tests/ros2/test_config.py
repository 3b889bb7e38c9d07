"""The ros2 backend's configuration: defaults load, every option loads, bad values are refused."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from hw_gateway.ros2.backend import Ros2Config
from hw_gateway.ros2.emulator import EmulatorSettings


def test_defaults_load_from_the_tag_alone(elbow1):
    cfg = Ros2Config.model_validate_json('{"kind": "ros2"}')
    assert cfg.ns(elbow1) == "/elbow1" and cfg.command_type == "std_msgs/msg/Float64MultiArray"
    assert cfg.build(elbow1).state.value == "unconfigured"


def test_every_option_once(elbow1):
    cfg = Ros2Config.model_validate(
        {
            "kind": "ros2", "domain_id": 3, "namespace": "/lab/arm", "node_name": "gw",
            "muscle_state_topic": "m", "joint_state_topic": None, "command_topic": "c",
            "command_type": "sensor_msgs/msg/JointState", "zenoh_mode": "peer",
            "zenoh_connect": ["tcp/robot-router:7447"], "activate_timeout_s": 1.0,
            "stale_after_s": 0.05, "advance_timeout_s": 0.2,
        }
    )  # fmt: skip
    assert cfg.ns(elbow1) == "/lab/arm" and cfg.joint_state_topic is None


@pytest.mark.parametrize(
    "bad",
    [{"command_type": "std_msgs/msg/String"}, {"domain_id": 300}, {"stale_after_s": 0},
     {"typo_field": 1}],
)  # fmt: skip
def test_bad_options_are_refused(bad):
    with pytest.raises(ValidationError):
        Ros2Config.model_validate({"kind": "ros2", **bad})


def test_emulator_settings_refuse_unknown_faults():
    with pytest.raises(ValidationError):
        EmulatorSettings.model_validate({"faults": [{"kind": "meltdown"}]})


def test_bench_runs_and_writes_its_table(tmp_path, capsys):
    import json

    from hw_gateway.ros2.bench import main

    out = tmp_path / "bench.json"
    assert main(["--periods", "5", "--out", str(out)]) == 0
    rows = json.loads(out.read_text())["cases"]
    assert [(r["twin"], r["lockstep"]) for r in rows] == [("mirror", True), ("sim", True),
                                                          ("sim", False)]  # fmt: skip
    assert all(r["failed"] == 0 and r["median_ms"] > 0 for r in rows)
    assert "periods/s" in capsys.readouterr().out


def test_router_defaults_to_the_ros2_variable_then_the_bus(monkeypatch):
    monkeypatch.delenv("RMAE_ROS2_ZENOH_CONNECT", raising=False)
    monkeypatch.delenv("RMAE_ZENOH_CONNECT", raising=False)
    assert Ros2Config().zenoh_connect == ["tcp/127.0.0.1:7447"]
    monkeypatch.setenv("RMAE_ZENOH_CONNECT", "tcp/zenohd:7447")
    assert Ros2Config().zenoh_connect == ["tcp/zenohd:7447"]
    monkeypatch.setenv("RMAE_ROS2_ZENOH_CONNECT", "tcp/robot:7447, tcp/robot2:7447")
    assert Ros2Config().zenoh_connect == ["tcp/robot:7447", "tcp/robot2:7447"]
