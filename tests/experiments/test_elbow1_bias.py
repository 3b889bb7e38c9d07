"""The elbow1 experiment's --f-bias-n: the same robot under another bias tension."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.experiment import app
from experiments.elbow1 import with_bias_tension
from experiments.report import ELBOW1_F_BIAS_N, _target_angles
from schemas.robots import load_robot
from sim_plant.plant import SimPlant


def test_the_bias_changes_and_the_encoders_are_zeroed_under_it() -> None:
    spec = load_robot("elbow1")
    low = with_bias_tension(spec, 3.0)
    assert low.control.f_bias_n == 3.0 and spec.control.f_bias_n == ELBOW1_F_BIAS_N
    assert low.control.k_stiff_n_per_mm == spec.control.k_stiff_n_per_mm
    theta = np.array([spec.nominal_theta_rad])
    route = SimPlant(low).route_lengths_mm(theta)[0]
    for m, route_mm in zip(low.muscles, route, strict=True):
        # the encoder reads 0 at the nominal posture under the new bias
        stretch_mm = 1000.0 * m.elastic.stretch_m(3.0)
        assert route_mm - stretch_mm - m.length_origin_mm == pytest.approx(0.0, abs=1e-9)
    # less bias stretches the wires less, so their zero moves towards the route
    assert all(
        a.length_origin_mm > b.length_origin_mm
        for a, b in zip(low.muscles, spec.muscles, strict=True)
    )
    # the calibration state (slack wires at the nominal posture) is what the twin reads there
    cal = low.calibration_state()
    assert cal is not None
    origin = np.array([m.length_origin_mm for m in low.muscles])
    np.testing.assert_allclose(cal[1], route - origin, atol=1e-6)


@pytest.mark.parametrize("f_bias_n", [3.0, ELBOW1_F_BIAS_N])
def test_a_slack_command_leaves_the_new_bias_on_the_wire(f_bias_n: float) -> None:
    plant = SimPlant(with_bias_tension(load_robot("elbow1"), f_bias_n))
    plant.set_length_command(plant.l_ref_mm + 50.0)  # every wire paid out 50 mm
    for _ in range(300):
        plant.advance_period()
    # the arm hangs on its flexors; the extensor #3, shortened, keeps only the bias
    assert plant.true_tensions_n()[2] == pytest.approx(f_bias_n, abs=0.3)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), 300.0])
def test_an_impossible_bias_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="f_bias_n"):
        with_bias_tension(load_robot("elbow1"), bad)


def test_cli_refuses_an_impossible_bias(tmp_path) -> None:
    res = CliRunner().invoke(app, ["elbow1", "--out", str(tmp_path), "--f-bias-n", "-5"])
    assert res.exit_code != 0 and "--f-bias-n" in res.output
    assert not (tmp_path / "results.json").exists()


def test_targets_for_the_plot_fall_back_to_their_index() -> None:
    ctl = {"no_rupture_before_ol": {"without_r_per_target": [0.1, 0.2, 0.3]}}
    with_targets = {"controller": ctl, "targets_rad": [[0.5], [1.0], [1.5]]}
    assert _target_angles(with_targets).tolist() == [0.5, 1.0, 1.5]
    assert _target_angles({"controller": ctl}).tolist() == [1.0, 2.0, 3.0]


@pytest.mark.parametrize(("wind_in_frames", "verdict"), [(300, "b"), (0, "a")])
def test_under_a_low_bias_the_pull_waits_for_the_slack_to_wind_in(
    wind_in_frames: int, verdict: str
) -> None:
    from experiments.protocol import Rig
    from rmae import VerifyParams, run_pull_test
    from robot.geometry import GeometricModel

    spec = with_bias_tension(load_robot("elbow1"), 3.0)
    plant = SimPlant(spec, seed=0)
    i = spec.muscle_index(2)
    for _ in range(100):  # at rest under the bias
        plant.advance_period()
    before = float(plant.l_ref_mm[i])
    plant.rupture(2, "b", offset_mm=57.0)  # the wire end comes off; its motor winds ~2 s
    for _ in range(10):  # the detector's 0.1 s
        plant.advance_period()
    params = VerifyParams.from_control(spec.control, wind_in_frames=wind_in_frames)
    got, log = run_pull_test(Rig(plant, GeometricModel(spec)), i, before, params)
    assert got.value == verdict
    if verdict == "b":
        first_pull = next(k for k, st in enumerate(log) if st.l_ref_mm is not None)
        assert first_pull > 100  # it waited over a second for the wire to go taut
        assert log[-1].dl_mm < -30.0
