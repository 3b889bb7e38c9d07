"""The effect hook protocol and registry, with joint_damping as the worked example."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.robot import RobotSpec
from sim_plant.effects import (
    REGISTRY,
    Effect,
    EffectError,
    EffectParams,
    Reading,
    make_effect,
    param,
    parse_effect_arg,
    registry_as_dict,
)
from sim_plant.plant import SimPlant
from tests.sim_plant.conftest import hold

CONTRACT = {
    "routing_friction", "capstan_friction", "joint_damping", "joint_friction",
    "elastic_hysteresis", "stiffness_law", "wrap_radius", "encoder_offset", "loadcell_bias",
    "loadcell_gain", "sensor_delay", "payload_mass",
}  # fmt: skip


def test_registry_lists_the_contract_effects_with_units_and_ranges() -> None:
    assert set(REGISTRY) >= CONTRACT
    doc = registry_as_dict()
    for name, info in doc.items():
        assert info["name"] == name and info["models"] and info["hooks"]
        for p in info["params"].values():
            assert p["unit"] and p["min"] is not None and p["max"] is not None
            assert p["min"] <= p["default"] <= p["max"]


def test_parse_effect_arg() -> None:
    assert parse_effect_arg("joint_damping") == ("joint_damping", {})
    assert parse_effect_arg("joint_damping:damping_nms_per_rad=2.5,joint=1") == (
        "joint_damping",
        {"damping_nms_per_rad": 2.5, "joint": 1},
    )
    for bad, match in [("nosuch:a=1", "unknown effect"), ("joint_damping:x", "PARAM=VALUE"),
                       ("joint_damping:joint=abc", "not a number")]:  # fmt: skip
        with pytest.raises(EffectError, match=match):
            parse_effect_arg(bad)


def test_make_effect_validates_params_and_muscle() -> None:
    with pytest.raises(EffectError, match="damping_nms_per_rad"):
        make_effect("joint_damping", damping_nms_per_rad=-1.0)
    with pytest.raises(EffectError, match="bogus"):
        make_effect("joint_damping", bogus=1.0)
    with pytest.raises(EffectError, match="no muscle"):
        make_effect("joint_damping", muscle=2)
    e = make_effect("joint_damping", damping_nms_per_rad=3.0)
    assert e.describe() == {"name": "joint_damping", "damping_nms_per_rad": 3.0, "joint": 0}
    assert not e.recompiles() and not e.steps()


def _swing(plant: SimPlant, spec: RobotSpec) -> float:
    """Largest joint speed after a sudden command change [rad/s]."""
    plant.reset()
    l_ref = plant.l_ref_mm
    l_ref[0] -= 15.0
    plant.set_length_command(l_ref)
    peak = 0.0
    for _ in range(40):
        before = plant.true_joint_angles()
        plant.advance_period()
        speed = np.abs(plant.true_joint_angles() - before).max() / spec.control.period_s
        peak = max(peak, float(speed))
    return peak


def test_joint_damping_slows_motion_and_switches_at_run_time(spec: RobotSpec) -> None:
    plant = SimPlant(spec)
    base = plant.model.dof_damping[plant.ids.joint_dof].copy()
    free = _swing(plant, spec)
    plant.set_effect("joint_damping", damping_nms_per_rad=5.0)
    np.testing.assert_allclose(plant.model.dof_damping[plant.ids.joint_dof], base + 5.0)
    assert plant.active_effects() == [
        {"name": "joint_damping", "damping_nms_per_rad": 5.0, "joint": 0}
    ]
    assert _swing(plant, spec) < 0.7 * free
    plant.clear_effect("joint_damping")
    np.testing.assert_allclose(plant.model.dof_damping[plant.ids.joint_dof], base)
    assert _swing(plant, spec) == pytest.approx(free, rel=1e-9)
    with pytest.raises(ValueError, match="not active"):
        plant.clear_effect("joint_damping")


def test_joint_damping_leaves_a_resting_twin_alone(spec: RobotSpec) -> None:
    a, b = SimPlant(spec), SimPlant(spec, effects=[make_effect("joint_damping")])
    hold(a, 0.5)
    hold(b, 0.5)
    np.testing.assert_allclose(a.read().tension_n, b.read().tension_n, atol=0.05)
    np.testing.assert_allclose(a.read().length_mm, b.read().length_mm, atol=0.05)


class _Heavier(EffectParams):
    extra_kg: float = param(1.0, "kg", 0.0, 10.0, "mass added to the last body")


class _HeavierLastBody(Effect):
    """A spec-editing effect (not registered): switching it must recompile and keep the state."""

    name = "test_heavier"
    Params = _Heavier

    def on_spec(self, spec: RobotSpec) -> RobotSpec:
        last = spec.bodies[-1]
        heavier = last.model_copy(update={"mass_kg": last.mass_kg + self.params.extra_kg})  # type: ignore[attr-defined]
        return spec.model_copy(update={"bodies": [*spec.bodies[:-1], heavier]})


class _Bias(Effect):
    name = "test_bias"

    def on_reading(self, reading: Reading, plant: SimPlant) -> Reading:
        return reading.replace(tension_n=reading.tension_n + 7.0)


def test_spec_effects_recompile_and_reading_effects_chain(spec: RobotSpec) -> None:
    heavy = _HeavierLastBody(extra_kg=2.0)
    assert heavy.recompiles()
    plant = SimPlant(spec, effects=[heavy, _Bias()])
    assert plant.spec.bodies[-1].mass_kg == spec.bodies[-1].mass_kg + 2.0
    assert plant.model.body_mass[plant.ids.body[spec.bodies[-1].name]] == pytest.approx(
        spec.bodies[-1].mass_kg + 2.0
    )
    np.testing.assert_allclose(plant.read().tension_n, plant.true_tensions_n() + 7.0)
    theta, t = plant.true_joint_angles(), plant.t_ns
    plant._effects_changed(recompile=True)  # what set_effect does for spec effects
    np.testing.assert_array_equal(plant.true_joint_angles(), theta)
    assert plant.t_ns == t


class _Clock(Effect):
    name = "test_clock"

    def on_reset(self, plant: SimPlant) -> None:
        self.seen: list[int] = []

    def before_step(self, plant: SimPlant) -> None:
        self.seen.append(plant.t_ns)


def test_before_step_runs_every_step_with_the_plant_clock(spec: RobotSpec) -> None:
    clock = _Clock()
    plant = SimPlant(spec, effects=[clock])
    assert clock.seen == []  # the settling of reset is not history
    plant.advance_period()
    dt_ns = round(spec.control.timestep_s * 1e9)
    assert clock.seen == [
        k * dt_ns for k in range(round(spec.control.period_s / spec.control.timestep_s))
    ]
