"""The arm5 experiment's corrected twin taken from a ``rmae gap find`` folder: what it reads of
report.json, and a clear error for a folder that is not one."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from cli.experiment import app
from experiments.arm5.corrected import summary
from experiments.arm5.run import GapModelError, _gap
from experiments.arm5.seed import Config


def test_cli_refuses_a_gap_model_that_is_not_a_gap_find_folder(tmp_path) -> None:
    res = CliRunner().invoke(
        app,
        ["arm5", "--out", str(tmp_path / "out"), "--gap-model", str(tmp_path)],
        terminal_width=200,
    )
    text = " ".join(res.output.replace("│", " ").split())  # the error box may wrap the line
    assert res.exit_code != 0 and "--gap-model" in text
    assert "model.json and report.json" in text
    assert not (tmp_path / "out" / "results.json").exists()


def test_a_gap_folder_without_its_report_is_refused(tmp_path) -> None:
    (tmp_path / "model.json").write_text("{}")
    with pytest.raises(GapModelError, match="report.json"):
        _gap(Config.quick(), tmp_path / "out", tmp_path)


def test_summary_keeps_the_found_effects_or_the_partial_fix() -> None:
    doc = {
        "verdict": "partial",
        "effects": [],
        "partial": [{"name": "encoder_offset", "muscle": 7, "params": {"offset_mm": 24.8}}],
        "held_out_gap_before": 900.0,
        "held_out_gap_after": 3.0,
        "seconds": 12.0,
    }
    got = summary(json.loads(json.dumps(doc)))
    assert got["found"] == doc["partial"] and got["verdict"] == "partial"
    assert (got["held_out_gap_before"], got["held_out_gap_after"], got["seconds"]) == (900, 3, 12)
