"""The frame profile: CPU by leg from two status snapshots, one frame's way from stamps, and the
bench's profile mode over the real system (no timing is asserted)."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from bench.frame_profile import PATH, cpu_per_frame, timeline
from bench.profile_report import markdown
from bus.profile import Legs, frame_of
from cli.bench import app
from schemas.messages import LengthCommand, SensorFrame


def _legs(**cpu_ms: float) -> dict:
    return {"legs": {k.replace("__", ":"): {"cpu_ms": v, "n": 1} for k, v in cpu_ms.items()}}


def test_cpu_per_frame_splits_the_window_by_leg_and_leaves_the_rest_as_other() -> None:
    before = {"controller": _legs(sensors__receive=1.0, sensors__decode=2.0, sensors__handle=3.0)}
    after = {
        "controller": _legs(
            sensors__receive=11.0, sensors__decode=22.0, sensors__handle=63.0, command__send=20.0
        )
    }
    out = cpu_per_frame(before, after, {"controller": 0.2, "router": 0.05}, frames=100)
    row = out["controller"]
    assert row["total"] == 2.0  # 200 ms of CPU over 100 frames
    assert (row["receive"], row["decode"], row["send"]) == (0.1, 0.2, 0.2)
    assert abs(row["core"] - 0.4) < 1e-12, "handle less the sends it made"
    assert abs(row["other"] - 1.1) < 1e-12
    assert out["router"] == {"total": 0.5}, "no legs without a status"
    assert abs(out["total"]["total"] - 2.5) < 1e-12
    # a process whose first status went unanswered gets no split (its legs span its whole life)
    assert set(cpu_per_frame({}, after, {"controller": 0.2}, 100)["controller"]) == {"total"}


def test_timeline_joins_the_stamps_of_one_frame_across_processes() -> None:
    t0 = 1_000_000_000
    profiles: dict = {"gateway-sim": {"stamps": []}, "controller": {"stamps": []}}
    for frame in range(3):
        base = t0 + frame * 10_000_000
        for k, (proc, topic, leg) in enumerate(PATH):
            name = "gateway-sim" if proc == "gateway" else proc
            if frame == 2 and k == 3:
                continue  # this frame's command was never sent: it is left out
            profiles[name]["stamps"].append([topic, leg, frame, base + k * 100_000])
    tl = timeline(profiles)
    assert tl["frames"] == 2
    for st in tl["waits_ms"].values():
        assert st["n"] == 2 and abs(st["median"] - 0.1) < 1e-9
    last = f"{PATH[-1][0]}:{PATH[-1][1]}:{PATH[-1][2]}"
    assert abs(tl["since_publish_ms"][last]["median"] - 0.1 * (len(PATH) - 1)) < 1e-9


def test_legs_stamp_only_frames_and_only_when_tracing() -> None:
    frame = SensorFrame(
        robot="elbow1",
        seq=7,
        t_ns=0,
        theta_rad=[1.0],
        tension_n=[1.0],
        length_mm=[0.0],
        source="sim",
    )
    cmd = LengthCommand(seq=1, answers_seq=7, t_ns=0, l_ref_mm=[0.0], source="controller")
    assert frame_of(frame) == 7 and frame_of(cmd) == 7 and frame_of(object()) is None
    off, on = Legs(0), Legs(2)
    for legs in (off, on):
        legs.stamp("sensors", "rx", frame)
        legs.stamp("command", "send", cmd)
        legs.stamp("command", "send", cmd)
        legs.book("sensors:decode", 5_000_000)
    assert off.snapshot()["stamps"] == [] and len(on.snapshot()["stamps"]) == 2, "bounded"
    assert on.snapshot()["legs"]["sensors:decode"] == {"cpu_ms": 5.0, "n": 1}


def test_profile_mode_runs_the_system_and_writes_the_floor_and_the_profile(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    args = ["--out", str(out), "--robots", "elbow1", "--profile", "--quick"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    fl = doc["floor"]
    assert fl["zenoh_rtt_ms"]["median"] > 0 and fl["zenoh_rtt_ms"]["n"] > 100
    assert fl["numpy_chain_us"]["elbow1"] > 0 and fl["physics_period_ms"]["elbow1"] > 0
    assert fl["sensor_to_command_ms"] > fl["zenoh_rtt_ms"]["median"]
    assert doc["lockstep_rtf_by_robot"]["elbow1"]["median"] > 0
    cpu = doc["cpu_per_frame_ms"]["elbow1"]
    for proc in ("gateway-sim", "controller", "estimator", "detector", "learner", "router"):
        assert cpu[proc] > 0, proc
    assert abs(cpu["total"] - sum(v for k, v in cpu.items() if k != "total")) < 1e-9
    for mode in ("realtime", "lockstep"):
        prof = doc["frame_profile"]["elbow1"][mode]
        assert prof["timeline"]["frames"] > 10, mode
        ctl = prof["cpu_per_frame_ms"]["controller"]
        assert {"receive", "decode", "core", "send", "other"} <= set(ctl), mode
    assert "sensor_to_command_over_floor" in doc["comparison"]["floor"]
    assert "CPU per plant frame" in res.output
    assert markdown(doc).count("| elbow1 | lockstep |") >= 6
