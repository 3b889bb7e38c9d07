"""The controller core without a bus: model/r/target handling and one command per frame."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from rmae.model import RmaeModel
from rmae.params import ControlParams
from schemas import load_robot
from schemas.messages import JointTarget, RuptureState, SensorFrame
from services.controller.core import ControllerCore
from services.controller.service import ControllerSettings


@pytest.fixture(scope="module")
def spec():
    return load_robot("elbow1")


def _model(spec, version):
    m = RmaeModel.new(spec.name, spec.D, spec.M, seed=version)
    m.version = version
    return m


def _frame(spec, seq, t_ns=0):
    return SensorFrame(
        robot=spec.name,
        seq=seq,
        t_ns=t_ns,
        theta_rad=[0.5] * spec.D,
        tension_n=[20.0] * spec.M,
        length_mm=[0.0] * spec.M,
        source="sim",
    )


def test_no_model_no_command(spec):
    core = ControllerCore(spec)
    assert core.on_frame(_frame(spec, 0)) is None
    assert core.ignored["no_model"] == 1


def test_command_answers_the_frame(spec):
    core = ControllerCore(spec)
    assert core.on_model(_model(spec, 1))
    core.on_target(JointTarget(seq=0, t_ns=0, theta_ref_rad=[0.8], tau_ref_nm=[1.0]))
    cmd = core.on_frame(_frame(spec, 7, t_ns=10))
    assert cmd is not None and cmd.answers_seq == 7 and cmd.source == "controller"
    assert len(cmd.l_ref_mm) == spec.M and np.all(np.isfinite(cmd.l_ref_mm))


def test_stale_model_and_rupture_versions_are_ignored(spec):
    core = ControllerCore(spec)
    assert core.on_model(_model(spec, 3))
    assert not core.on_model(_model(spec, 2))
    assert core.model_version == 3
    st = RuptureState(
        version=2, t_ns=0, r=[1, 0, 1], states=["intact", "a", "intact"], offsets_mm=[0.0] * 3
    )
    assert core.on_rupture(st)
    assert not core.on_rupture(RuptureState.all_intact(spec))
    np.testing.assert_array_equal(core.controller.r, [1, 0, 1])


def test_without_r_keeps_all_intact(spec):
    core = ControllerCore(spec, use_rupture=False)
    core.on_model(_model(spec, 1))
    st = RuptureState(
        version=1, t_ns=0, r=[1, 0, 1], states=["intact", "a", "intact"], offsets_mm=[0.0] * 3
    )
    core.on_rupture(st)
    np.testing.assert_array_equal(core.controller.r, [1, 1, 1])


def test_targets_take_effect_at_their_plant_time(spec):
    core = ControllerCore(spec)
    core.on_target(JointTarget(seq=1, t_ns=1_000, theta_ref_rad=[1.0]))
    core.on_target(JointTarget(seq=0, t_ns=0, theta_ref_rad=[0.2]))
    assert core.target_at(500)[1][0] == pytest.approx(0.2)
    assert core.target_at(1_000)[1][0] == pytest.approx(1.0)


def test_one_solve_per_target_sent_over_move_s(spec):
    core = ControllerCore(spec, move_s=1.0)
    core.on_model(_model(spec, 1))
    core.on_target(JointTarget(seq=0, t_ns=0, theta_ref_rad=[0.8], tau_ref_nm=[1.0]))
    period = 10_000_000
    cmds = [np.array(core.on_frame(_frame(spec, k, k * period)).l_ref_mm) for k in range(150)]
    assert core.solves == 1
    np.testing.assert_allclose(cmds[0], [0.0] * spec.M)  # starts from the measured lengths
    np.testing.assert_allclose(cmds[50], 0.5 * cmds[100])
    np.testing.assert_array_equal(cmds[100], cmds[149])  # then holds
    st = RuptureState(
        version=1, t_ns=0, r=[1, 0, 1], states=["intact", "a", "intact"], offsets_mm=[0.0] * 3
    )
    core.on_rupture(st)
    core.on_frame(_frame(spec, 150, 150 * period))
    assert core.solves == 2, "a new r re-solves at once"


def test_the_tension_bound_setting_reaches_the_controller(spec, monkeypatch):
    monkeypatch.delenv("RMAE_CONTROLLER_TENSION_BOUND", raising=False)
    assert ControllerSettings.load().tension_bound == "none"  # the paper's L_control by default
    monkeypatch.setenv("RMAE_CONTROLLER_TENSION_BOUND", "bias")
    assert ControllerSettings.load().tension_bound == "bias"
    monkeypatch.setenv("RMAE_CONTROLLER_TENSION_BOUND", "hard")
    with pytest.raises(ValidationError, match="tension_bound"):
        ControllerSettings.load()
    core = ControllerCore(spec, params=ControlParams(tension_bound="bias"))
    core.on_model(_model(spec, 1))
    assert core.controller.params.tension_bound == "bias"
    assert ControllerCore(spec).params.tension_bound == "none"  # the library: the paper's
