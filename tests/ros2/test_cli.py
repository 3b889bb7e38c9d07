"""``rmae ros2 graph`` and ``rmae ros2 emulate`` on a loopback router."""

from __future__ import annotations

from typer.testing import CliRunner

from cli.main import app


def test_graph_lists_the_driver_and_its_topics(start_robot, router):
    start_robot()
    res = CliRunner().invoke(app, ["ros2", "graph", "--connect", router[0]])
    assert res.exit_code == 0, res.output
    assert "NN  /elbow1/muscle_driver" in res.output
    assert (
        "MP  /elbow1/muscle_driver  /elbow1/muscle_states  sensor_msgs/msg/JointState" in res.output
    )
    assert "MS  /elbow1/muscle_driver  /elbow1/muscle_length_targets" in res.output


def test_graph_says_when_nothing_is_there(router):
    res = CliRunner().invoke(app, ["ros2", "graph", "--connect", router[0], "--domain-id", "9",
                                   "--timeout", "0.3"])  # fmt: skip
    assert res.exit_code == 1 and "no ROS 2 entity on domain 9" in res.output


def test_emulate_runs_for_its_duration(router):
    res = CliRunner().invoke(app, ["ros2", "emulate", "--twin", "mirror", "--duration", "0.1",
                                   "--connect", router[0]])  # fmt: skip
    assert res.exit_code == 0, res.output
