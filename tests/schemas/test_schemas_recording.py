"""MCAP recordings: real files round trip, filters, and a writer that dies mid-file."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from mcap.reader import make_reader

from schemas import codec, keys
from schemas import messages as m
from schemas.recording import BusReader, BusRecord, BusRecorder, read_all
from schemas.testing import toy_robot

from .schemas_examples import examples

SPEC = toy_robot(2, 4)


def _frame(seq: int) -> m.SensorFrame:
    return m.SensorFrame(
        robot="toy",
        seq=seq,
        t_ns=seq * 10_000_000,
        theta_rad=[0.0, 0.1],
        tension_n=[1.0] * 4,
        length_mm=[float(seq)] * 4,
        source="sim",
    )


def test_round_trip_all_messages_and_standard_mcap(tmp_path: Path) -> None:
    path = tmp_path / "bus.mcap"
    sent = examples(SPEC)
    with BusRecorder(path, metadata={"robot": "toy"}) as rec:
        for i, msg in enumerate(sent):
            rec.write_message(f"rmae/toy/x{i % 3}", msg, t_ns=i)
        rec.write("rmae/toy/raw", b"\x01\x02", "zenoh/bytes", t_ns=99, log_time_ns=5)
    reader = BusReader(path)
    got = [msg for _, msg in reader.messages("rmae/toy/x*")]
    assert got == sent and not reader.truncated
    assert reader.metadata == {"robot": "toy"}
    per_topic = {f"rmae/toy/x{k}": len(range(k, len(sent), 3)) for k in range(3)}
    assert reader.topics() == {**per_topic, "rmae/toy/raw": 1}
    ((raw, log_ns),) = list(reader.entries("rmae/toy/raw"))
    assert raw == BusRecord("rmae/toy/raw", "zenoh/bytes", 99, b"\x01\x02") and log_ns == 5
    with open(path, "rb") as f:  # the standard reader sees channels, schemas and a summary
        mc = make_reader(f)
        summary = mc.get_summary()
        assert summary is not None and summary.statistics.message_count == len(sent) + 1
        schemas = {s.name: s.encoding for s in summary.schemas.values()}
        assert schemas["rmae.SensorFrame"] == "jsonschema"
        x0 = [c for c in summary.channels.values() if c.topic == "rmae/toy/x0"]
        assert {c.message_encoding for c in x0} == {"msgpack"}  # one channel per encoding
        assert "rmae.SensorFrame" in {c.metadata["schema"] for c in x0}


def test_filters_by_glob_and_time(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with BusRecorder(path) as rec:
        for seq in range(10):
            rec.write_message(keys.sensors("toy"), _frame(seq), t_ns=seq)
            rec.write_message(keys.sensors("arm"), _frame(seq), t_ns=seq)
    assert len(read_all(path)) == 20
    assert len(read_all(path, "rmae/toy/**")) == 10
    assert len(read_all(path, "rmae/*/sensors")) == 20
    assert read_all(path, "rmae/*/command") == []
    assert [r.t_ns for r in BusReader(path).records("rmae/arm/*", start_ns=3, end_ns=6)] == [
        3,
        4,
        5,
    ]


def test_decoding_errors_surface_or_are_skipped(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    with BusRecorder(path) as rec:
        rec.write_message("rmae/toy/sensors", _frame(1), t_ns=1)
        rec.write("rmae/toy/sensors", b"\xc1", codec.encoding_for(m.SensorFrame), t_ns=2)
    reader = BusReader(path)
    assert len(list(reader.messages(spec=SPEC, skip_invalid=True))) == 1
    with pytest.raises(codec.BusDecodeError):
        list(reader.messages(spec=SPEC))


def test_truncated_file_reads_up_to_the_tear(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    with BusRecorder(path, chunk_size_bytes=2_000) as rec:
        for seq in range(300):
            rec.write_message("rmae/toy/sensors", _frame(seq), t_ns=seq)
    data = path.read_bytes()
    full = len(read_all(path))
    assert full == 300
    seen = []
    for cut in range(0, len(data), max(1, len(data) // 40)):
        torn = tmp_path / f"cut{cut}.mcap"
        torn.write_bytes(data[:cut])
        reader = BusReader(torn)
        got = [r.t_ns for r in reader]
        assert got == list(range(len(got)))  # a clean prefix, never garbage
        assert reader.truncated
        seen.append(len(got))
    assert seen == sorted(seen) and seen[-1] > 200  # most of the data survives a late tear


def test_killed_writer_leaves_a_readable_file(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    script = textwrap.dedent(f"""
        import os, time
        from schemas.recording import BusRecorder
        from schemas import messages as m
        rec = BusRecorder({str(path)!r}, chunk_size_bytes=1_000, flush_interval_s=0.0)
        for seq in range(200):
            f = m.SensorFrame(robot="toy", seq=seq, t_ns=seq, theta_rad=None,
                              tension_n=[1.0], length_mm=[2.0], source="sim")
            rec.write_message("rmae/toy/sensors", f, t_ns=seq)
        os._exit(9)  # dies without close(): no summary, no footer
    """)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    proc = subprocess.run([sys.executable, "-c", script], env=env, timeout=60)
    assert proc.returncode == 9
    reader = BusReader(path)
    got = [r.t_ns for r in reader]
    assert reader.truncated
    assert got == list(range(len(got))) and len(got) >= 199  # flushed after every message


def test_json_recordings_for_foxglove_read_back_as_bus_payloads(tmp_path: Path) -> None:
    path = tmp_path / "fox.mcap"
    sent = examples(SPEC)
    with BusRecorder(path, message_encoding="json") as rec:
        for i, msg in enumerate(sent):
            rec.write_message("rmae/toy/x", msg, t_ns=i)
        rec.write("rmae/toy/raw", b"\xc1", "zenoh/bytes", t_ns=99)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        encodings = {c.topic: c.message_encoding for c in summary.channels.values()}
        assert encodings == {"rmae/toy/x": "json", "rmae/toy/raw": "msgpack"}
    with open(path, "rb") as f:  # a JSON channel holds plain JSON documents
        first = next(iter(make_reader(f).iter_messages(topics=["rmae/toy/x"])))[2]
        assert json.loads(first.data)["seq"] == 7
    reader = BusReader(path)
    assert [msg for _, msg in reader.messages("rmae/toy/x")] == sent
    assert [r.payload for r in reader.records("rmae/toy/x")] == [codec.encode(x) for x in sent]
    with pytest.raises(ValueError, match="msgpack or json"):
        BusRecorder(tmp_path / "bad.mcap", message_encoding="cbor")
