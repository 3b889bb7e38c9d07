"""Render smoke test and the ``rmae sim`` command-line contracts (typer's CliRunner)."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app
from schemas.codec import to_plain
from schemas.recording import read_all
from schemas.robots import load_robot
from sim_plant.render import render_png

runner = CliRunner()


def _ok(*args: str) -> str:
    res = runner.invoke(app, ["sim", *args])
    assert res.exit_code == 0, res.output
    return res.output


def _bad(args: list[str], name: str) -> None:
    res = runner.invoke(app, ["sim", *args])
    assert res.exit_code == 2, res.output
    assert name in res.output


def test_render_png_shows_the_robot(tmp_path: Path, robot: str) -> None:
    spec = load_robot(robot)
    path = render_png(spec, np.array(spec.nominal_theta_rad), tmp_path / "twin.png")
    img = matplotlib.image.imread(path)
    assert img.shape[:2] == (480, 640) and img.std() > 0.05  # not a blank frame


def test_info_and_effects_print_json() -> None:
    spec = json.loads(_ok("info", "--robot", "arm5"))
    assert spec["name"] == "arm5" and len(spec["muscles"]) == 10
    effects = json.loads(_ok("effects"))
    assert effects["joint_damping"]["params"]["damping_nms_per_rad"]["unit"] == "N m s/rad"


def test_run_records_sensors_and_commands(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    summary = json.loads(
        _ok(
            "run",
            "--robot",
            "elbow1",
            "--duration",
            "1.5",
            "--seed",
            "2",
            "--out",
            str(out),
            "--rupture",
            "2:a@0.8",
            "--effect",
            "joint_damping:damping_nms_per_rad=1",
        )  # fmt: skip
    )
    assert summary["frames"] == 150 and summary["ruptures"][0]["t_ns"] == 800_000_000
    recs = read_all(out)
    sensors = [to_plain(r.payload) for r in recs if r.key == "rmae/elbow1/sensors"]
    commands = [to_plain(r.payload) for r in recs if r.key == "rmae/elbow1/command"]
    assert len(sensors) == len(commands) == 150
    assert [s["seq"] for s in sensors] == list(range(150))
    assert {"seq", "t_ns", "theta_rad", "tension_n", "length_mm"} <= set(sensors[0])
    assert len(commands[0]["l_ref_mm"]) == 3
    f2 = np.array([s["tension_n"][1] for s in sensors])
    assert f2[:80].min() > 10.0 and np.abs(f2[81:]).max() < 1e-6  # #2 broke at 0.8 s


def test_run_is_deterministic_for_a_seed(tmp_path: Path) -> None:
    payloads = []
    for name in ("a.mcap", "b.mcap"):
        _ok(
            "run",
            "--robot",
            "arm5",
            "--duration",
            "0.3",
            "--seed",
            "5",
            "--out",
            str(tmp_path / name),
        )
        payloads.append([r.payload for r in read_all(tmp_path / name)])
    assert payloads[0] == payloads[1]


def test_render_and_bench(tmp_path: Path) -> None:
    out = tmp_path / "elbow.png"
    _ok("render", "--robot", "elbow1", "--theta-deg", "60", "--out", str(out))
    assert out.stat().st_size > 1000
    bench = json.loads(_ok("bench", "--robot", "elbow1", "--seconds", "0.2", "--repeats", "1"))
    assert bench["steps"] == 200 and bench["steps_per_s"] > 0 and bench["real_time_factor"] > 0


RUN = ["run", "--robot", "elbow1", "--duration", "1", "--out", "x.mcap"]
BAD = [
    (["info", "--robot", "nosuch"], "--robot"),
    ([*RUN, "--rupture", "3:a@0.5"], "--rupture"),  # not rupturable
    ([*RUN, "--rupture", "2:b@0.5"], "--rupture"),  # (b) without offset
    ([*RUN, "--rupture", "2:a@5"], "--rupture"),  # after the end
    ([*RUN, "--rupture", "2-a"], "--rupture"),
    ([*RUN, "--effect", "nosuch"], "--effect"),
    ([*RUN, "--effect", "joint_damping:damping_nms_per_rad=-3"], "--effect"),
    ([*RUN, "--targets", "nofile.json"], "--targets"),
    ([*RUN, "--noise", "0.01,-1,0"], "--noise"),
    ([*RUN, "--noise", "0.01"], "--noise"),
    (["render", "--robot", "arm5", "--theta-deg", "10,20", "--out", "x.png"], "--theta-deg"),
    (["render", "--robot", "elbow1", "--theta-deg", "500", "--out", "x.png"], "--theta-deg"),
]


@pytest.mark.parametrize(("args", "name"), BAD)
def test_bad_arguments_name_the_argument_and_exit_2(
    args: list[str], name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    _bad(args, name)
    assert not any(tmp_path.iterdir())  # never acted on


def test_targets_file(tmp_path: Path) -> None:
    targets = tmp_path / "t.json"
    targets.write_text(json.dumps([[0.8], [1.4]]))
    out = tmp_path / "r.mcap"
    summary = json.loads(
        _ok(
            "run",
            "--robot",
            "elbow1",
            "--duration",
            "2",
            "--hold-s",
            "1",
            "--targets",
            str(targets),
            "--out",
            str(out),
        )  # fmt: skip
    )
    assert summary["targets"] == 2 and abs(summary["final_theta_error_rad"][0]) < 0.05


def test_run_with_a_model_file_switches_its_effects_on(tmp_path: Path) -> None:
    from schemas.robots import load_robot
    from sim_plant.gap.report import model_document, write_json

    model = tmp_path / "model.json"
    entry = {"name": "loadcell_bias", "muscle": 1, "params": {"bias_n": 7.0}}
    write_json(model, model_document(load_robot("elbow1"), [entry]))
    base = ["run", "--robot", "elbow1", "--duration", "0.3", "--seed", "3"]
    _ok(*base, "--out", str(tmp_path / "nominal.mcap"))
    _ok(*base, "--out", str(tmp_path / "model.mcap"), "--model", str(model))
    f = {}
    for name in ("nominal", "model"):
        recs = read_all(tmp_path / f"{name}.mcap")
        f[name] = np.array(
            [to_plain(r.payload)["tension_n"] for r in recs if r.key == "rmae/elbow1/sensors"]
        )
    bias = (f["model"] - f["nominal"]).mean(axis=0)
    assert abs(bias[0] - 7.0) < 0.5 and np.abs(bias[1:]).max() < 0.5
    _bad(
        [*base, "--out", str(tmp_path / "x.mcap"), "--model", str(tmp_path / "none.json")],
        "--model",
    )
    _bad(["run", "--robot", "arm5", "--duration", "0.3", "--out", str(tmp_path / "y.mcap"),
          "--model", str(model)], "--model")  # fmt: skip


def test_a_robot_file_that_fails_validation_is_refused_with_every_error(tmp_path: Path) -> None:
    doc = json.loads(load_robot("elbow1").model_dump_json())
    doc["bodies"][1]["mass_kg"] = -1.0
    doc["joints"][0]["range_rad"] = "wide"
    bad = tmp_path / "changed.json"
    bad.write_text(json.dumps(doc))
    res = runner.invoke(app, ["sim", "info", "--robot", str(bad)], terminal_width=200)
    text = " ".join(res.output.replace("│", " ").split())
    assert res.exit_code == 2
    assert "2 validation error(s) for RobotSpec" in text
    assert "bodies.1.mass_kg: Input should be greater than 0 (got -1.0)" in text
    assert "joints.0.range_rad" in text
