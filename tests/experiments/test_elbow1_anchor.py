"""The elbow1 experiment's anchor option: the calibration state and the learner's params."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.experiment import app
from experiments.elbow1 import Config, calibration_state, online_params
from schemas.robots import load_robot
from sim_plant.plant import SimPlant


@pytest.fixture(scope="module")
def plant() -> SimPlant:
    return SimPlant(load_robot("elbow1"))


def test_calibration_state_is_the_spec_zero_with_slack_wires(plant: SimPlant) -> None:
    spec = plant.spec
    theta, l_mm = calibration_state(plant)
    assert theta.tolist() == spec.nominal_theta_rad
    # encoders read 0 there under f_bias, so with slack wires they read the stretch at f_bias
    stretch_mm = [1000.0 * m.elastic.stretch_m(spec.control.f_bias_n) for m in spec.muscles]
    np.testing.assert_allclose(l_mm, stretch_mm, atol=1e-3)
    assert np.all(np.abs(l_mm) < 10.0)  # far from the paper's l(θ=0) row on this robot


def test_online_params_per_anchor(plant: SimPlant) -> None:
    kinds = {a: online_params(replace(Config(), anchor=a), plant) for a in ("none", "zero")}
    assert kinds["none"].anchor_kind == "none" and kinds["zero"].anchor_kind == "zero"
    cal = online_params(replace(Config(), anchor="calibration"), plant)
    theta, l_mm = calibration_state(plant)
    assert cal.anchor_kind == "calibration"
    assert cal.anchor_theta_rad == tuple(theta) and cal.anchor_l_mm == tuple(l_mm)
    assert Config().anchor == "calibration"  # the experiment's default: the retaken results


def test_cli_refuses_an_unknown_anchor(tmp_path) -> None:
    res = CliRunner().invoke(app, ["elbow1", "--out", str(tmp_path), "--anchor", "origin"])
    assert res.exit_code != 0 and "--anchor" in res.output
    assert not (tmp_path / "results.json").exists()


def test_cli_refuses_an_unknown_tension_bound(tmp_path) -> None:
    res = CliRunner().invoke(app, ["elbow1", "--out", str(tmp_path), "--tension-bound", "hard"])
    assert res.exit_code != 0 and "--tension-bound" in res.output
    assert not (tmp_path / "results.json").exists()
