"""The replay plant: recorded frames in order, commands recorded not acted on, end, loop, pacing."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hw_gateway.backends import parse_backend_config
from hw_gateway.backends.replay import END_OF_RECORDING, ReplayConfig, load_frames
from hw_gateway.contract import Code
from schemas import keys
from schemas.messages import SensorFrame
from schemas.recording import BusRecorder


def _active(plant):
    assert plant.configure().ok and plant.activate().ok
    return plant


def test_plays_every_recorded_frame_in_order(make_replay, recording, elbow1):
    frames = load_frames(recording, elbow1)
    assert len(frames) == 150
    p = _active(make_replay())
    for k, f in enumerate(frames):
        r = p.read().reading
        assert r.t_ns == f.t_ns
        np.testing.assert_array_equal(r.tension_n, f.tension_n)
        np.testing.assert_array_equal(r.length_mm, f.length_mm)
        np.testing.assert_array_equal(r.theta_rad, f.theta_rad)
        res = p.advance()
        assert res.ok == (k < len(frames) - 1)
    assert p.finished


def test_commands_are_recorded_but_never_change_the_log(make_replay, recording, elbow1):
    frames = load_frames(recording, elbow1)
    p = _active(make_replay())
    far = np.asarray(frames[0].length_mm) - 80.0
    assert p.write(far).ok
    assert p.advance().ok
    np.testing.assert_array_equal(p.read().reading.length_mm, frames[1].length_mm)
    assert len(p.commands) == 1 and p.n_commands == 1
    assert p.commands[0].t_ns == frames[0].t_ns
    np.testing.assert_array_equal(p.commands[0].l_ref_mm, far)
    assert p.write(np.full(elbow1.M, np.nan)).code is Code.INVALID
    assert len(p.commands) == 1, "a refused command is not recorded"


def test_end_of_recording_holds_the_last_frame(make_replay, recording, elbow1):
    last = load_frames(recording, elbow1)[-1]
    p = _active(make_replay(start_s=1.45))
    for _ in range(5):
        p.advance()
    res = p.advance()
    assert res.code is Code.ERROR and res.reason == END_OF_RECORDING
    assert p.read().reading.t_ns == last.t_ns


def test_loop_keeps_plant_time_going_forward(make_replay, elbow1):
    p = _active(make_replay(start_s=1.0, end_s=1.1, loop=True))
    times = []
    for _ in range(25):
        times.append(p.read().reading.t_ns)
        assert p.advance().ok
    steps = np.diff(times)
    assert np.all(steps > 0)
    assert np.allclose(steps, elbow1.control.period_s * 1e9, atol=1e3)
    assert p.laps == 2


def test_window_selects_frames(make_replay, recording, elbow1):
    frames = load_frames(recording, elbow1)
    p = _active(make_replay(start_s=0.5, end_s=0.6))
    assert len(p.frames) == 10
    assert p.read().reading.t_ns == frames[50].t_ns


def test_rate_factor_paces_on_the_wall_clock(make_replay):
    def wall(**kw):
        p = _active(make_replay(end_s=0.41, **kw))
        p.advance()  # pacing starts from the first advance
        t0 = time.monotonic()
        while p.advance().ok:
            pass
        return time.monotonic() - t0

    # 0.39 s of plant time after the first advance: 0.039 s at 10x, far less unpaced
    assert wall(rate_factor=10.0) >= 0.035
    assert wall(rate_factor=None) < wall(rate_factor=10.0)


def test_offset_is_kept_beside_the_log(make_replay, recording, elbow1):
    frames = load_frames(recording, elbow1)
    p = _active(make_replay())
    number = elbow1.rupturable[0]
    i = elbow1.muscle_index(number)
    assert p.set_length_offset(number, 5.0).ok
    assert p.advance().ok
    shift = 5.0 - frames[0].length_mm[i]
    assert p.read().reading.length_mm[i] == pytest.approx(frames[1].length_mm[i] + shift)


def test_bad_recordings_are_refused_by_name(make_replay, tmp_path, elbow1):
    p = make_replay(path=tmp_path / "missing.mcap")
    res = p.configure()
    assert res.code is Code.ERROR and "does not exist" in res.reason
    empty = tmp_path / "other_robot.mcap"
    with BusRecorder(empty) as rec:
        frame = SensorFrame(robot="arm5", seq=0, t_ns=0, theta_rad=None, tension_n=[1.0] * 10,
                            length_mm=[0.0] * 10, source="sim")  # fmt: skip
        rec.write_message(keys.sensors("arm5"), frame, 0)
    res = make_replay(path=empty).configure()
    assert res.code is Code.ERROR and "no rmae/elbow1/sensors frames" in res.reason
    res = make_replay(start_s=100.0).configure()
    assert res.code is Code.ERROR and "no frame" in res.reason


def test_config_validates_through_the_union(recording):
    cfg = parse_backend_config({"kind": "replay", "path": str(recording), "rate_factor": 2.0})
    assert isinstance(cfg, ReplayConfig) and cfg.rate_factor == 2.0
    with pytest.raises(ValueError):
        parse_backend_config({"kind": "replay", "path": str(recording), "rate_factor": -1.0})
    with pytest.raises(ValueError):
        parse_backend_config({"kind": "replay"})
