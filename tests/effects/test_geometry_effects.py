"""The geometry effects: each edits the description the twin and the geometric model are built
from (or, for the joint-angle sensor, only its reading), where its placement says."""

from __future__ import annotations

import numpy as np
import pytest

from robot.geometry import GeometricModel
from schemas.robot import RobotSpec
from sim_plant.effects import EffectError, make_effect
from sim_plant.gap.report import effect_entries, model_document
from sim_plant.gap.select import Candidate
from sim_plant.plant import SimPlant
from tests.effects.conftest import Run


def test_an_attachment_offset_moves_that_point_in_the_twin_and_the_geometric_model(
    elbow: RobotSpec,
) -> None:
    e = make_effect("attachment_offset", muscle=1, point=2, dx_mm=4.0, dz_mm=-15.0)
    moved = e.on_spec(elbow)
    assert moved.muscles[0].points[1].pos_m == pytest.approx((0.038, 0.0, -0.085))
    assert moved.muscles[0].points[0] == elbow.muscles[0].points[0]
    assert moved.muscles[1:] == elbow.muscles[1:]
    plant = SimPlant(elbow, effects=[e])
    site = plant.model.site("m1_p1").pos
    np.testing.assert_allclose(site, [0.038, 0.0, -0.085])
    theta = np.linspace(0.3, 2.2, 7)[:, None]
    # the straight-line model of the corrected description: only muscle 1 changes, with posture
    d = GeometricModel(moved).lengths_mm(theta) - GeometricModel(elbow).lengths_mm(theta)
    assert np.abs(d[:, 1:]).max() < 1e-9 and np.ptp(d[:, 0]) > 1.0
    # the corrected model file carries the moved point in its robot, not as an effect on top
    c = Candidate("attachment_offset", 1, "point", 2)
    doc = model_document(elbow, effect_entries((c,), {c.key: {"dx_mm": 4.0, "dy_mm": 0.0,
                                                              "dz_mm": -15.0}}))  # fmt: skip
    assert doc["effects"] == [] and doc["geometry_applied"][0]["params"]["point"] == 2
    assert RobotSpec.model_validate(doc["robot"]) == moved
    with pytest.raises(EffectError, match="point"):
        make_effect("attachment_offset", muscle=1, point=3).check(elbow)


def test_a_longer_link_moves_its_mass_out_and_a_lighter_one_weighs_less(elbow: RobotSpec) -> None:
    longer = make_effect("link_length", scale=1.1).on_spec(elbow)
    fore = longer.bodies[1]
    assert fore.mass_kg == elbow.bodies[1].mass_kg
    assert fore.com_m == pytest.approx((0.0, 0.0, -0.22)) and fore.visual_to_m[2] == -0.33
    assert fore.inertia_kgm2 == pytest.approx((0.01135 * 1.21, 0.01135 * 1.21, 0.0004))
    q = np.array([[1.0]])
    g0, g1 = (GeometricModel(s).gravity_torque_nm(q)[0, 0] for s in (elbow, longer))
    assert g1 == pytest.approx(1.1 * g0)
    lighter = make_effect("link_mass", scale=0.9).on_spec(elbow)
    assert lighter.bodies[1].mass_kg == pytest.approx(1.35)
    assert GeometricModel(lighter).gravity_torque_nm(q)[0, 0] == pytest.approx(0.9 * g0)
    assert SimPlant(elbow, effects=[make_effect("link_mass", scale=0.9)]).model.body(
        "forearm"
    ).mass[0] == pytest.approx(1.35)


def test_a_longer_upper_arm_carries_the_forearm_out() -> None:
    from schemas.robots import load_robot

    arm5 = load_robot("arm5")
    longer = make_effect("link_length", scale=1.1, body=4).on_spec(arm5)
    elbow_link = next(b for b in longer.bodies if b.name == "elbow_link")
    assert elbow_link.pos_m == pytest.approx((0.0, 0.0, -0.308))


def test_a_tilted_axis_is_a_unit_vector_at_the_tilt_angle(elbow: RobotSpec) -> None:
    tilted = make_effect("joint_axis_tilt", tilt_a_deg=5.0, tilt_b_deg=2.0).on_spec(elbow)
    a = np.array(tilted.joints[0].axis)
    assert np.linalg.norm(a) == pytest.approx(1.0)
    angle = np.degrees(np.arccos(a @ np.array([0.0, -1.0, 0.0])))
    assert angle == pytest.approx(np.degrees(np.arctan(np.hypot(np.tan(0.0873), 0.0349))), 0.01)
    theta = np.linspace(0.3, 2.2, 5)[:, None]
    d = GeometricModel(tilted).lengths_mm(theta) - GeometricModel(elbow).lengths_mm(theta)
    assert np.abs(d).max() > 0.3


def test_a_joint_encoder_offset_moves_the_angle_reading_only(nominal: Run, with_effect) -> None:
    run = with_effect("joint_encoder_offset", offset_deg=2.0)
    np.testing.assert_allclose(run.theta - nominal.theta, np.radians(2.0), atol=1e-9)
    np.testing.assert_allclose(run.f, nominal.f, atol=1e-9)
    np.testing.assert_allclose(run.l, nominal.l, atol=1e-9)


def test_backlash_lags_by_half_the_play_and_holds_on_reversal(nominal: Run, with_effect) -> None:
    run = with_effect("backlash", play_deg=2.0)
    np.testing.assert_allclose(run.true_theta, nominal.true_theta, atol=1e-9)
    lag = run.theta[:, 0] - nominal.theta[:, 0]
    half = np.radians(1.0)
    assert np.all(np.abs(lag) <= half + 1e-9)
    # after five frames of steady motion the play is taken up: half of it behind the link
    dq = np.diff(nominal.true_theta[:, 0])
    steady = [k for k in range(5, len(dq)) if np.all(np.abs(dq[k - 5 : k]) > 5e-3)]
    up = [k for k in steady if dq[k - 1] > 0]
    down = [k for k in steady if dq[k - 1] < 0]
    assert len(up) > 20 and len(down) > 20
    assert lag[up] == pytest.approx(-half, abs=1e-6)
    assert lag[down] == pytest.approx(half, abs=1e-6)
    # and on a reversal it holds still: the reading moves less than the link
    still = np.abs(np.diff(run.theta[:, 0])) < 1e-9
    assert still.sum() > 5 and np.abs(dq[still]).max() > 1e-4
