"""The emulator as a real process (its entry point), backed by the MuJoCo twin, and its options."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from hw_gateway.ros2.emulator import emulator_argv, parse_args
from hw_gateway.ros2.node import ros_graph, zenoh_config

ROOT = Path(__file__).parents[2]


def test_options_parse_into_settings():
    s = parse_args(["--robot", "arm5", "--effect", "routing_friction:friction_n=2.5",
                    "--rupture", "2:a@1.5", "--rupture", "4:b@2:20", "--fault", "nan@3",
                    "--lockstep", "--connect", "tcp/127.0.0.1:1"])  # fmt: skip
    assert s.robot == "arm5" and s.lockstep and s.zenoh_connect == ["tcp/127.0.0.1:1"]
    assert s.twin_fields["effects"] == [{"name": "routing_friction", "params": {"friction_n": 2.5}}]
    assert [(r.number, r.kind, r.at_s, r.offset_mm) for r in s.ruptures] == [
        (2, "a", 1.5, 0.0), (4, "b", 2.0, 20.0)]  # fmt: skip
    assert s.faults[0].kind == "nan" and s.faults[0].at_s == 3.0
    with pytest.raises(ValueError):
        parse_args(["--fault", "explode@1"])


def test_argv_builder_round_trips_through_the_parser():
    argv = emulator_argv(
        "elbow1",
        ["tcp/127.0.0.1:9"],
        lockstep=True,
        ruptures=["2:b@1:5"],
        effects=["joint_friction:friction_nm=0.5"],
        faults=["silence@2"],
    )
    assert argv[:3] == [sys.executable, "-m", "hw_gateway.ros2.emulator"]
    s = parse_args(argv[3:])
    assert s.lockstep and s.zenoh_connect == ["tcp/127.0.0.1:9"] and s.faults[0].kind == "silence"
    assert (s.ruptures[0].kind, s.ruptures[0].offset_mm) == ("b", 5.0)


@pytest.fixture
def emulator_process(router):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = emulator_argv("elbow1", router, lockstep=True, ruptures=["2:a@0.5"],
                        effects=["joint_friction:friction_nm=0.5"])  # fmt: skip
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    yield proc
    if proc.poll() is None:
        proc.kill()
        proc.wait(timeout=5)


def test_rupture_inside_the_process_is_seen_only_in_the_data(
    emulator_process, make_gateway, elbow1
):
    plant = make_gateway(activate_timeout_s=20.0)  # the process imports MuJoCo first
    assert plant.configure().ok
    assert plant.activate().ok
    i = elbow1.muscle_index(2)
    l_hold = plant.read().reading.length_mm.copy()
    tension, t_s = [], []
    for _ in range(100):  # 1 s of twin time, lock-step
        assert plant.write(l_hold).ok
        assert plant.advance().ok
        r = plant.read().reading
        tension.append(r.tension_n[i])
        t_s.append(r.t_ns)
    t = (np.array(t_s) - t_s[0]) * 1e-9
    before, after = np.array(tension)[t < 0.45], np.array(tension)[t > 0.7]
    assert before.min() > 5.0, "the intact muscle carries tension"
    assert after.max() < 1.0, "after the rupture the muscle carries none"
    np.testing.assert_allclose(np.diff(t), elbow1.control.period_s, atol=1e-6)

    emulator_process.send_signal(signal.SIGTERM)
    assert emulator_process.wait(timeout=10) == 0
    out = emulator_process.stdout.read().decode()
    assert "rupture #2 (a)" in out
    with zenoh.open(zenoh_config("client", [plant.config.zenoh_connect[0]])) as s:
        deadline = time.monotonic() + 3.0
        while any(e.node_name == "muscle_driver" for e in ros_graph(s, timeout_s=0.3)):
            assert time.monotonic() < deadline, "the driver's tokens outlived it"
