"""Physical effects change the twin where they act, and switched to their neutral value change
nothing at all; sensors stay calibrated (readings equal the true values)."""

from __future__ import annotations

import numpy as np
import pytest

from sim_plant.effects import make_effect
from sim_plant.plant import SimPlant
from tests.effects.conftest import Run


def _calibrated(run: Run) -> None:
    np.testing.assert_allclose(run.theta, run.true_theta, atol=1e-12)
    np.testing.assert_allclose(run.f, run.true_f, atol=1e-9)
    np.testing.assert_allclose(run.l, run.true_l, atol=1e-9)


def _loop_width(run: Run, i: int) -> float:
    """Tension gap between flexing and extending at matching joint angles (muscle i)."""
    q, f = run.true_theta[:, 0], run.true_f[:, i]
    out_, back = slice(50, 130), slice(170, 250)
    grid = np.linspace(1.0, 1.6, 20)
    up = np.interp(grid, q[out_], f[out_])
    down = np.interp(grid, q[back][::-1], f[back][::-1])
    return float(np.mean(np.abs(up - down)))


@pytest.mark.parametrize(
    ("name", "neutral"),
    [
        ("routing_friction", {"muscle": 2, "friction_n": 0.0}),
        ("capstan_friction", {"muscle": 2, "mu_theta": 0.0}),
        ("joint_friction", {"friction_nm": 0.0}),
        ("elastic_hysteresis", {"muscle": 1, "force_n": 0.0}),
        ("stiffness_law", {"muscle": 3, "k1_scale": 1.0, "k2_scale": 1.0}),
        ("wrap_radius", {"scale": 1.0}),
        ("payload_mass", {"mass_kg": 0.0}),
        ("slack", {"muscle": 2, "slack_mm": 0.0}),
    ],
)
def test_neutral_value_changes_nothing(name, neutral, nominal: Run, with_effect) -> None:
    run = with_effect(name, **neutral)
    np.testing.assert_allclose(run.channels(), nominal.channels(), atol=1e-8)


def test_routing_friction_widens_the_tension_loop_and_only_that_route(
    nominal: Run, with_effect
) -> None:
    run = with_effect("routing_friction", muscle=2, friction_n=4.0)
    _calibrated(run)
    m, ids = run.plant.model, run.plant.ids
    base = nominal.plant.model.tendon_frictionloss
    np.testing.assert_allclose(
        m.tendon_frictionloss[ids.route_tendon[1]] - base[ids.route_tendon[1]], 4.0
    )
    others = [ids.route_tendon[0], ids.route_tendon[2], *ids.tendon]
    np.testing.assert_array_equal(m.tendon_frictionloss[others], base[others])
    assert _loop_width(run, 1) > _loop_width(nominal, 1) + 1.0


def test_capstan_friction_follows_the_tension(with_effect) -> None:
    run = with_effect("capstan_friction", muscle=2, mu_theta=0.2)
    _calibrated(run)
    p = run.plant
    f = p.true_tensions_n()
    p.step(1)
    fl = p.model.tendon_frictionloss[p.ids.route_tendon[1]]
    base = p.base_spec.muscles[1].routing_friction_n
    # set before the step from the tension then: one step later the tension has hardly moved
    assert fl == pytest.approx(base + (1 - np.exp(-0.2)) * f[1], rel=1e-3)
    assert p.model.tendon_frictionloss[p.ids.route_tendon[0]] == base


def test_capstan_loop_grows_with_load(elbow, script) -> None:
    from tests.effects.conftest import run_script

    lo = run_script(elbow, script, [make_effect("capstan_friction", muscle=1, mu_theta=0.3)])
    hi_script = script - 8.0  # shorter commands: every wire carries more
    hi = run_script(elbow, hi_script, [make_effect("capstan_friction", muscle=1, mu_theta=0.3)])
    hi_nom = run_script(elbow, hi_script)
    lo_nom = run_script(elbow, script)
    assert _loop_width(hi, 0) - _loop_width(hi_nom, 0) > _loop_width(lo, 0) - _loop_width(lo_nom, 0)


def test_joint_friction_acts_in_the_hinge_only(nominal: Run, with_effect) -> None:
    run = with_effect("joint_friction", friction_nm=0.4)
    _calibrated(run)
    p, q = run.plant, nominal.plant
    dof = p.ids.joint_dof[0]
    assert p.model.dof_frictionloss[dof] - q.model.dof_frictionloss[dof] == pytest.approx(0.4)
    np.testing.assert_array_equal(p.model.tendon_frictionloss, q.model.tendon_frictionloss)
    assert _loop_width(run, 2) > _loop_width(nominal, 2) + 1.0


def _off_law_n(run: Run, spec, i: int) -> np.ndarray:
    """Wire tension minus what the elastic law gives for the stretch (route - l - origin)."""
    route = run.plant.route_lengths_mm(run.true_theta)[:, i]
    x_m = (route - run.true_l[:, i] - spec.muscles[i].length_origin_mm) / 1000.0
    law = spec.muscles[i].elastic
    return run.true_f[:, i] - (law.k1_n_per_m * x_m + law.k2_n_per_m2 * x_m**2)


def test_hysteresis_makes_a_loop_in_force_against_stretch(elbow, nominal: Run, with_effect) -> None:
    run = with_effect("elastic_hysteresis", muscle=1, force_n=4.0, yield_mm=0.05)
    _calibrated(run)
    np.testing.assert_allclose(_off_law_n(nominal, elbow, 0), 0.0, atol=1e-6)
    off = _off_law_n(run, elbow, 0)
    # loading and unloading sit on either side of the law, by up to the hysteretic force
    assert off.max() > 1.5 and off.min() < -1.5 and np.abs(off).max() <= 4.0 + 1e-6
    np.testing.assert_allclose(_off_law_n(run, elbow, 2), 0.0, atol=1e-6)


def test_stiffness_law_changes_that_elastic_element_only(nominal: Run, with_effect) -> None:
    run = with_effect("stiffness_law", muscle=3, k1_scale=1.5, k2_scale=0.5, k3_n_per_m3=1e6)
    _calibrated(run)
    p, q = run.plant.model, nominal.plant.model
    t = run.plant.ids.tendon
    assert p.tendon_stiffness[t[2]] == pytest.approx(1.5 * q.tendon_stiffness[t[2]])
    np.testing.assert_allclose(
        p.tendon_stiffnesspoly[t[2]], [0.5 * q.tendon_stiffnesspoly[t[2], 0], 1e6]
    )
    np.testing.assert_array_equal(p.tendon_stiffness[t[:2]], q.tendon_stiffness[t[:2]])
    # same tension needs less stretch: the extensor's length reading moves at rest
    assert abs(run.l[-1, 2] - nominal.l[-1, 2]) > 0.2


def test_wrap_radius_changes_route_lengths_where_routes_wrap(
    elbow, nominal: Run, with_effect
) -> None:
    run = with_effect("wrap_radius", scale=1.3)
    _calibrated(run)
    q = np.array([[0.5], [1.5], [2.2]])
    d = run.plant.route_lengths_mm(q) - nominal.plant.route_lengths_mm(q)
    assert np.abs(d).max() > 3.0
    assert run.plant.model.geom_size[run.plant.model.geom("elbow_wrap").id, 0] == pytest.approx(
        1.3 * elbow.wraps[0].radius_m
    )


def test_payload_mass_loads_the_flexors(elbow, nominal: Run, with_effect) -> None:
    run = with_effect("payload_mass", mass_kg=0.5)
    _calibrated(run)
    body = run.plant.ids.body["forearm"]
    assert run.plant.model.body_mass[body] == pytest.approx(elbow.bodies[-1].mass_kg + 0.5)
    # the forearm sags under the same commands and the flexors carry more at rest
    assert run.theta[-1, 0] < nominal.theta[-1, 0] - 0.01
    assert run.f[-1, :2].sum() > nominal.f[-1, :2].sum() + 3.0


def test_effects_reject_bad_parameters_and_muscles(elbow) -> None:
    from sim_plant.effects import EffectError

    with pytest.raises(EffectError, match="friction_n"):
        make_effect("routing_friction", muscle=1, friction_n=-1.0)
    with pytest.raises(EffectError, match="muscle"):
        SimPlant(elbow, effects=[make_effect("loadcell_bias", muscle=7)])
    with pytest.raises(EffectError, match="joints"):
        SimPlant(elbow, effects=[make_effect("joint_friction", joint=3)])
    with pytest.raises(EffectError, match="takes no muscle"):
        make_effect("sensor_delay", muscle=1)


def test_slack_is_wound_up_by_the_motor_on_that_muscle_only(nominal: Run, with_effect) -> None:
    run = with_effect("slack", muscle=1, slack_mm=30.0)
    _calibrated(run)
    m, ids = run.plant.model, run.plant.ids
    base = nominal.plant.model.tendon_lengthspring
    np.testing.assert_allclose(m.tendon_lengthspring[ids.tendon[0], 1] - base[ids.tendon[0], 1],
                               0.030)  # fmt: skip
    np.testing.assert_array_equal(m.tendon_lengthspring[ids.tendon[1:]], base[ids.tendon[1:]])
    # the stiffness loop winds most of the slack in (the length moves 25 of 30 mm) while the
    # joint barely moves: the wire only pulls again at the loop's floor tension f_bias
    dl = run.l[-1] - nominal.l[-1]
    assert dl[0] < -20.0 and np.all(np.abs(dl[1:]) < 2.0)
    assert abs(run.theta[-1, 0] - nominal.theta[-1, 0]) < 0.06
    f_bias = run.plant.spec.control.f_bias_n
    assert run.f[-1, 0] < nominal.f[-1, 0] - 5.0 and run.f[-1, 0] > f_bias - 1.0
