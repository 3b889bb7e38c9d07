"""Finds on several recordings compared: what all of them take, what only some (uncertain)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from cli.gap import app
from schemas.robots import load_robot
from sim_plant.effects import make_effect
from sim_plant.gap.agree import agreement, effect_key, read_reports
from sim_plant.gap.data import write_measured
from sim_plant.gap.excitation import ExcitationConfig
from sim_plant.gap.record import record
from sim_plant.gap.stats import GapDataError

runner = CliRunner()


def _doc(verdict: str, effects: list[dict[str, Any]], partial: list[dict[str, Any]] = ()) -> dict:
    return {"robot": "elbow1", "verdict": verdict, "effects": list(effects),
            "partial": list(partial), "held_out_gap_after": 1.0}  # fmt: skip


def _e(name: str, ci: float, muscle: int | None = None, **params: float) -> dict[str, Any]:
    e: dict[str, Any] = {"name": name, "params": params, "ci": {p: ci for p in params}}
    if muscle is not None:
        e["muscle"] = muscle
    return e


def test_an_effect_only_one_recording_takes_is_uncertain() -> None:
    bias = _e("loadcell_bias", 0.05, 2, bias_n=3.0)
    a = _doc("effects", [bias, _e("temperature_drift", 1e-4, beta_per_k=-0.002)])
    b = _doc("effects", [_e("loadcell_bias", 0.05, 2, bias_n=3.02)])
    doc = agreement([a, b], ["a", "b"])
    assert doc["verdict"] == "uncertain" and doc["uncertain"] == ["temperature_drift"]
    got = {e["effect"]: e for e in doc["effects"]}
    assert got["loadcell_bias#2"]["status"] == "consistent"
    assert got["loadcell_bias#2"]["values_disagree"] == []
    assert got["loadcell_bias#2"]["params"]["bias_n"]["spread"] == pytest.approx(0.02)
    assert got["temperature_drift"]["taken_in"] == ["a"]


def test_the_same_effects_agree_unless_their_values_do_not() -> None:
    a = _doc("effects", [_e("payload_mass", 0.002, mass_kg=0.099)])
    b = _doc("effects", [_e("payload_mass", 0.002, mass_kg=0.120)])
    doc = agreement([a, b], ["s7", "s8"])
    assert doc["verdict"] == "effects" and doc["uncertain"] == []
    assert doc["effects"][0]["values_disagree"] == ["mass_kg"]  # 21 g apart, CIs of 2 g
    # named in one, a partial correction in the other: the role differs, so it is uncertain
    c = _doc("unexplained", [], [_e("payload_mass", 0.002, mass_kg=0.1)])
    doc = agreement([a, c], ["s7", "s9"])
    assert doc["verdict"] == "uncertain" and doc["uncertain"] == ["payload_mass"]
    both = agreement([c, c], ["x", "y"])
    assert both["verdict"] == "unexplained"


def test_bad_sets_of_finds_are_refused(tmp_path: Path) -> None:
    a = _doc("none", [])
    with pytest.raises(GapDataError, match="two or more"):
        agreement([a], ["a"])
    with pytest.raises(GapDataError, match="different robots"):
        agreement([a, {**a, "robot": "arm5"}], ["a", "b"])
    with pytest.raises(GapDataError, match="no report.json"):
        read_reports([tmp_path / "nothing"])
    (tmp_path / "torn").mkdir()
    (tmp_path / "torn" / "report.json").write_text("{")
    with pytest.raises(GapDataError, match="not a report"):
        read_reports([tmp_path / "torn"])
    assert effect_key({"name": "attachment_offset", "muscle": 1, "where": {"point": 2}}) == (
        "attachment_offset#1@point=2"
    )


@pytest.mark.slow
def test_find_over_two_recordings_writes_each_find_and_their_agreement(tmp_path: Path) -> None:
    spec = load_robot("elbow1")
    bias = make_effect("loadcell_bias", muscle=2, bias_n=3.0)
    short = ExcitationConfig(trajectories=4, moves_per_trajectory=2)
    files = []
    for seed in (3, 4):
        f = tmp_path / f"session{seed}.mcap"
        write_measured(f, spec, record(spec, [bias], seed=seed, config=short))
        files.append(f)
    out = tmp_path / "gap"
    args = ["find", "--robot", "elbow1", "--out", str(out), "--candidates",
            "loadcell_bias,loadcell_gain", "--floor", "1.3"]  # fmt: skip
    for f in files:
        args += ["--measured", str(f)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    for name in ("1-session3", "2-session4"):
        assert (out / name / "report.json").is_file() and (out / name / "model.json").is_file()
    doc = json.loads((out / "agreement.json").read_text())
    assert list(doc["verdicts"]) == ["1-session3", "2-session4"]
    bias_row = next(e for e in doc["effects"] if e["effect"] == "loadcell_bias#2")
    assert bias_row["status"] == "consistent", doc
    assert abs(bias_row["params"]["bias_n"]["mean"] - 3.0) < 0.1
    assert "loadcell_bias#2" in (out / "agreement.md").read_text()
    # the finds already on disk compare again without a search
    res = runner.invoke(app, ["agree", str(out / "1-session3"), str(out / "2-session4"),
                              "--out", str(tmp_path / "again")])  # fmt: skip
    assert res.exit_code == 0, res.output
    again = json.loads((tmp_path / "again" / "agreement.json").read_text())
    assert again["effects"] == doc["effects"]
    res = runner.invoke(app, ["agree", str(out / "1-session3"), "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "two or more" in res.output


def test_a_bad_second_recording_is_refused_before_any_search(tmp_path: Path) -> None:
    spec = load_robot("elbow1")
    good = tmp_path / "good.mcap"
    short = ExcitationConfig(trajectories=2, moves_per_trajectory=1)
    write_measured(good, spec, record(spec, [], seed=1, config=short))
    torn = tmp_path / "torn.mcap"
    torn.write_bytes(good.read_bytes()[:200])
    out = tmp_path / "gap"
    res = runner.invoke(app, ["find", "--robot", "elbow1", "--out", str(out),
                              "--measured", str(good), "--measured", str(torn)])  # fmt: skip
    assert res.exit_code == 2 and "torn.mcap" in res.output
    assert not (out / "1-good" / "report.json").exists()  # no search ran
