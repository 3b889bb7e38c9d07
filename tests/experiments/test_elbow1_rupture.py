"""The elbow1 experiment's ruptured #2: a held reading, or a motor that winds to its stop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.experiment import app
from experiments.elbow1 import Config, Elbow1
from experiments.report import _notes


def _cut_and_move(cfg: Config) -> tuple[Elbow1, list[float], list[np.ndarray]]:
    """#2 cut at reset, then two length commands 20 mm apart; #2's reading after each."""
    exp = Elbow1(0, cfg)
    exp._reset(rupture=True)
    readings, commands = [], []
    for shift in (0.0, -20.0):
        cmd = exp.plant.l_ref_mm
        cmd[exp.i] += shift
        exp.plant.set_length_command(cmd)
        exp.rig.rest(1.0)
        readings.append(float(exp.rig.reading.length_mm[exp.i]))
        commands.append(exp.plant.l_ref_mm)
    return exp, readings, commands


def test_a_held_reading_stays_where_it_broke() -> None:
    exp, readings, _ = _cut_and_move(Config())
    assert readings[0] == pytest.approx(readings[1], abs=0.5)


def test_a_wound_reading_follows_the_command_at_the_over_wind_stop() -> None:
    exp, readings, commands = _cut_and_move(replace(Config(), rupture_wind=True))
    stop = exp.spec.control.dl_verify_max_mm
    for reading, cmd in zip(readings, commands, strict=True):
        # the stop is a soft joint limit: f_bias presses the slide ~2 mm into it
        assert reading == pytest.approx(cmd[exp.i] - stop, abs=3.0)
    assert readings[1] - readings[0] == pytest.approx(-20.0, abs=1.0)
    assert exp.out["rupture_wind"] is True


def test_wind_and_a_held_length_exclude_each_other(tmp_path) -> None:
    with pytest.raises(ValueError, match="exclude"):
        Elbow1(0, replace(Config(), rupture_wind=True, rupture_hold_mm=100.0))
    res = CliRunner().invoke(
        app, ["elbow1", "--out", str(tmp_path), "--rupture-wind", "--rupture-hold-mm", "100"]
    )
    assert res.exit_code != 0 and "--rupture-wind" in res.output
    assert not (tmp_path / "results.json").exists()


def test_the_notes_say_the_wire_winds() -> None:
    base = {
        "anchor": {"kind": "none", "theta_rad": [], "l_mm": []},
        "carried_samples": [0],
        "a_prime_start": "reading",
    }
    wound = _notes({**base, "rupture_wind": True})
    assert "`--rupture-wind`" in wound and "over-wind stop" in wound
    assert "stays at" not in wound
    assert "stays at its value" in _notes(base)
