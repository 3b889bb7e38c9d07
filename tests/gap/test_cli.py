"""``rmae gap record`` and the argument checks of ``rmae gap find`` (the search itself is tested
in test_workflow.py)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from typer.testing import CliRunner

from cli.gap import app
from schemas.robots import load_robot
from sim_plant.gap.data import read_measured

runner = CliRunner()


def _text(output: str) -> str:
    """The error text without the box the terminal draws around it."""
    return re.sub(r"[\s│╭╮╰╯─]+", " ", output)


def test_record_writes_frames_commands_and_temperature(tmp_path: Path) -> None:
    out = tmp_path / "m.mcap"
    res = runner.invoke(app, ["record", "--robot", "elbow1", "--out", str(out), "--seed", "2",
                              "--effect", "slack:muscle=1,slack_mm=3"])  # fmt: skip
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    m = read_measured(out, load_robot("elbow1"))
    assert m.n_frames == summary["frames"] and len(m.starts) == summary["trajectories"] == 6
    assert m.temperature_c is not None and m.temperature_c[-1] - m.temperature_c[0] > 10.0
    bare = tmp_path / "bare.mcap"
    res = runner.invoke(
        app, ["record", "--robot", "elbow1", "--out", str(bare), "--no-temperature"]
    )
    assert res.exit_code == 0, res.output
    assert read_measured(bare, load_robot("elbow1")).temperature_c is None


def test_bad_arguments_are_refused_before_anything_runs(tmp_path: Path) -> None:
    res = runner.invoke(app, ["record", "--robot", "elbow1", "--out", str(tmp_path / "x.mcap"),
                              "--effect", "backlash:mm=2"])  # fmt: skip
    assert res.exit_code != 0 and not (tmp_path / "x.mcap").exists()
    no = str(tmp_path / "no.mcap")
    gap = str(tmp_path / "gap")
    res = runner.invoke(app, ["find", "--robot", "elbow1", "--measured", no, "--out", gap,
                              "--candidates", "slack_wire"])  # fmt: skip
    assert res.exit_code == 2 and "unknown effects" in _text(res.output)
    res = runner.invoke(app, ["find", "--robot", "elbow1", "--measured", no, "--out", gap])
    assert res.exit_code == 2 and "no such file" in _text(res.output)
    assert not (tmp_path / "gap").exists()


def test_a_robot_file_that_fails_validation_is_refused_with_every_error(tmp_path: Path) -> None:
    doc = json.loads(load_robot("elbow1").model_dump_json())
    doc["bodies"][1]["mass_kg"] = -1.0
    doc["muscles"][0]["elastic"]["k1_n_per_m"] = "stiff"
    bad = tmp_path / "changed.json"
    bad.write_text(json.dumps(doc))
    res = runner.invoke(app, ["record", "--robot", str(bad), "--out", str(tmp_path / "x.mcap")])
    text = _text(res.output)
    assert res.exit_code == 2 and not (tmp_path / "x.mcap").exists()
    assert "2 validation error(s) for RobotSpec" in text
    assert "bodies.1.mass_kg: Input should be greater than 0 (got -1.0)" in text
    assert "muscles.0.elastic.k1_n_per_m: Input should be a valid number" in text


def test_exclude_and_program_name_registry_effects(tmp_path: Path) -> None:
    no, gap = str(tmp_path / "no.mcap"), str(tmp_path / "gap")
    res = runner.invoke(app, ["find", "--robot", "elbow1", "--measured", no, "--out", gap,
                              "--exclude", "payload_mass", "--exclude", "slack_wire"])  # fmt: skip
    assert res.exit_code == 2 and "unknown effects ['slack_wire']" in _text(res.output)
    out = str(tmp_path / "x.mcap")
    res = runner.invoke(app, ["record", "--robot", "elbow1", "--out", out, "--program",
                              "separate:payload_mass"])  # fmt: skip
    assert res.exit_code == 2 and "separate:A,B" in _text(res.output)


def test_the_floor_option_reaches_the_verdicts_rule(tmp_path: Path, monkeypatch) -> None:
    import sim_plant.gap.data as data
    import sim_plant.gap.find as find_mod

    seen = {}

    def fake_find(spec, m, out, rules=None, **kw):
        seen["rules"] = rules
        left = {"line": "Remaining gap: none."}
        return {"verdict": "none", "verdict_floor": rules.verdict_floor, "remaining": left}

    monkeypatch.setattr(data, "read_measured", lambda path, spec: None)
    monkeypatch.setattr(find_mod, "find", fake_find)
    got = tmp_path / "m.mcap"
    got.write_bytes(b"")
    args = ["find", "--robot", "elbow1", "--measured", str(got), "--out", str(tmp_path / "g")]
    res = runner.invoke(app, [*args, "--floor", "1.4"])
    assert res.exit_code == 0, res.output
    assert seen["rules"].verdict_floor == 1.4 and json.loads(res.output)["verdict_floor"] == 1.4
    assert not seen["rules"].floor_from_noise  # the user's floor is used as given
    res = runner.invoke(app, args)
    assert res.exit_code == 0 and seen["rules"].verdict_floor == 1.1
    assert seen["rules"].floor_from_noise
    res = runner.invoke(app, [*args, "--floor", "0.8"])
    assert res.exit_code == 2 and "the floor is a chi2/N >= 1" in _text(res.output)
