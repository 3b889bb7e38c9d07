"""Recording live traffic: real router, real MCAP file, message times from the payloads."""

from __future__ import annotations

import threading
import time

import zenoh
from typer.testing import CliRunner

from bus import build_config
from bus.tap import BusTap
from cli.record import app as record_app
from schemas import codec, keys
from schemas import messages as m
from schemas.recording import BusReader, BusRecorder


def _frame(seq: int) -> m.SensorFrame:
    return m.SensorFrame(
        robot="toy",
        seq=seq,
        t_ns=1_000 + seq,
        theta_rad=[0.0],
        tension_n=[1.0] * 3,
        length_mm=[2.0] * 3,
        source="sim",
    )


def _publish(endpoint: str, n: int, stop: threading.Event | None = None) -> None:
    with zenoh.open(build_config(connect=[endpoint])) as s:
        pub = s.declare_publisher(
            keys.sensors("toy"), encoding=zenoh.Encoding(codec.encoding_for(m.SensorFrame))
        )
        end = time.monotonic() + 5
        while not pub.matching_status.matching and time.monotonic() < end:
            time.sleep(0.01)
        for seq in range(n):
            pub.put(codec.encode(_frame(seq)))
        s.put("rmae/toy/raw", b"\xc1", encoding=zenoh.Encoding("zenoh/bytes"))
        if stop is not None:
            stop.wait(5)


def test_tap_records_payloads_with_message_times(endpoint, tmp_path) -> None:
    path = tmp_path / "live.mcap"
    before = time.time_ns()
    with zenoh.open(build_config(connect=[endpoint])) as s, BusRecorder(path) as rec:
        tap = BusTap(s, rec, ["rmae/toy/**"])
        _publish(endpoint, 50)
        end = time.monotonic() + 5
        while tap.counters.msgs_out < 51 and time.monotonic() < end:
            time.sleep(0.02)
        tap.close()
    records = list(BusReader(path).entries())
    frames = [(r, log) for r, log in records if r.key == "rmae/toy/sensors"]
    assert [r.t_ns for r, _ in frames] == [1_000 + i for i in range(50)]
    assert all(log >= before for _, log in frames)
    raw = [r for r, _ in records if r.key == "rmae/toy/raw"]
    assert len(raw) == 1 and raw[0].payload == b"\xc1" and raw[0].t_ns >= before
    decoded = [msg for _, msg in BusReader(path).messages("rmae/toy/sensors")]
    assert decoded == [_frame(i) for i in range(50)]


def test_record_command(endpoint, tmp_path) -> None:
    path = tmp_path / "cli.mcap"
    stop = threading.Event()
    publisher = threading.Thread(target=lambda: (time.sleep(0.5), _publish(endpoint, 5, stop)))
    publisher.start()
    try:
        result = CliRunner().invoke(
            record_app,
            ["--out", str(path), "--connect", endpoint, "--duration", "1.5", "--foxglove"],
        )
    finally:
        stop.set()
        publisher.join()
    assert result.exit_code == 0, result.output
    assert BusReader(path).topics().get("rmae/toy/sensors") == 5
