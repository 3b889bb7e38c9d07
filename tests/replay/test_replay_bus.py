"""The gateway process with the replay backend on a real loopback bus: the log, frame by frame."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import zenoh

from bus import build_config
from bus.tap import BusTap
from hw_gateway.backends.replay import load_frames
from hw_gateway.service import GatewayService
from hw_gateway.settings import GatewaySettings
from schemas import keys
from schemas.recording import BusReader, BusRecorder


@pytest.fixture
def endpoint():
    from bus.router import free_tcp_endpoint, router

    ep = free_tcp_endpoint()
    with router([ep]):
        yield ep


def test_replayed_frames_are_the_recorded_ones(endpoint, recording, elbow1, tmp_path):
    settings = GatewaySettings(
        robot="elbow1",
        zenoh_connect=[endpoint],
        lockstep=True,
        step_timeout_s=0.005,
        backend={"kind": "replay", "path": str(recording), "rate_factor": None},
    )
    svc = GatewayService(settings)
    again = tmp_path / "again.mcap"
    with (
        zenoh.open(build_config(connect=[endpoint])) as client,
        BusRecorder(again) as rec,
    ):
        tap = BusTap(client, rec, [keys.sensors("elbow1")])
        time.sleep(0.3)  # the tap's subscription reaches the router before the first frame
        thread = threading.Thread(target=svc.run, daemon=True)
        thread.start()
        deadline = time.monotonic() + 20.0
        while svc.core.frames < 150 and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.2)
        svc.stop()
        thread.join(5)
        tap.close()
    played = [m for _, m in BusReader(again).messages(keys.sensors("elbow1"))]
    original = load_frames(recording, elbow1)
    by_t = {f.t_ns: f for f in played}
    assert len(by_t) == len(original), "every recorded frame was published once at its time"
    for f in original:
        got = by_t[f.t_ns]
        np.testing.assert_array_equal(got.tension_n, f.tension_n)
        np.testing.assert_array_equal(got.length_mm, f.length_mm)
        np.testing.assert_array_equal(got.theta_rad, f.theta_rad)
