"""Temperature drift: every elastic element's stiffness follows the temperature it is told, or a
warm-up when it is told nothing."""

from __future__ import annotations

import numpy as np
import pytest

from sim_plant.effects import EffectError, make_effect
from sim_plant.effects.thermal import TEMPERATURE
from sim_plant.plant import SimPlant


def _stiffness_after_a_step(elbow, effect) -> np.ndarray:
    plant = SimPlant(elbow, effects=[effect])
    plant.reset(theta_rad=np.array([1.0]))
    plant.advance_period()
    return plant.model.tendon_stiffness[plant.ids.tendon].copy()


def test_stiffness_follows_the_fed_temperature(elbow) -> None:
    nominal = SimPlant(elbow)
    k0 = nominal.model.tendon_stiffness[nominal.ids.tendon].copy()
    e = make_effect("temperature_drift", beta_per_k=-0.01, t0_c=25.0)
    e.set_input(TEMPERATURE, 45.0)
    np.testing.assert_allclose(_stiffness_after_a_step(elbow, e), 0.8 * k0)
    e.set_input(TEMPERATURE, 25.0)
    np.testing.assert_allclose(_stiffness_after_a_step(elbow, e), k0)


def test_without_a_feed_the_elements_warm_up_over_time(elbow) -> None:
    e = make_effect("temperature_drift", beta_per_k=-0.01, warmup_k=20.0, warmup_tau_s=1.0)
    plant = SimPlant(elbow, effects=[e])
    plant.reset(theta_rad=np.array([1.0]))
    k0 = SimPlant(elbow).model.tendon_stiffness[plant.ids.tendon]
    for _ in range(300):  # 3 s = 3 time constants
        plant.advance_period()
    scale = plant.model.tendon_stiffness[plant.ids.tendon] / k0
    np.testing.assert_allclose(scale, 1.0 - 0.01 * 20.0 * (1 - np.exp(-3.0)), rtol=2e-3)


def test_a_cut_wire_stays_cut_and_bad_inputs_are_refused(elbow) -> None:
    e = make_effect("temperature_drift", beta_per_k=-0.01)
    e.set_input(TEMPERATURE, 40.0)
    plant = SimPlant(elbow, effects=[e])
    plant.reset(theta_rad=np.array([1.0]))
    plant.rupture(2, "a")
    plant.advance_period()
    t = plant.ids.tendon[1]
    assert plant.model.tendon_stiffness[t] == 0.0 and not plant.model.tendon_stiffnesspoly[t].any()
    with pytest.raises(EffectError, match="no input"):
        e.set_input("humidity", 0.5)
    with pytest.raises(EffectError, match="no input"):
        make_effect("joint_damping").set_input(TEMPERATURE, 30.0)
