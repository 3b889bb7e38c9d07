"""Sensor-side effects change only what is read, and only on their channels."""

from __future__ import annotations

import numpy as np

from tests.effects.conftest import Run


def _same_physics(a: Run, b: Run) -> None:
    np.testing.assert_array_equal(a.true_theta, b.true_theta)
    np.testing.assert_array_equal(a.true_f, b.true_f)
    np.testing.assert_array_equal(a.true_l, b.true_l)


def test_loadcell_bias_moves_only_that_tension(nominal: Run, with_effect) -> None:
    run = with_effect("loadcell_bias", muscle=2, bias_n=4.0)
    _same_physics(run, nominal)
    np.testing.assert_allclose(run.f[:, 1] - nominal.f[:, 1], 4.0, atol=1e-9)
    np.testing.assert_array_equal(run.f[:, [0, 2]], nominal.f[:, [0, 2]])
    np.testing.assert_array_equal(run.theta, nominal.theta)
    np.testing.assert_array_equal(run.l, nominal.l)


def test_loadcell_gain_scales_only_that_tension(nominal: Run, with_effect) -> None:
    run = with_effect("loadcell_gain", muscle=3, gain=1.2)
    _same_physics(run, nominal)
    np.testing.assert_allclose(run.f[:, 2], 1.2 * nominal.f[:, 2], rtol=1e-12)
    np.testing.assert_array_equal(run.f[:, :2], nominal.f[:, :2])
    np.testing.assert_array_equal(run.l, nominal.l)


def test_sensor_delay_shifts_every_channel_by_the_delay(nominal: Run, with_effect) -> None:
    run = with_effect("sensor_delay", delay_ms=20.0)  # two control periods
    _same_physics(run, nominal)
    np.testing.assert_allclose(run.channels()[10:], nominal.channels()[8:-2], atol=1e-9)
    assert np.abs(run.channels() - nominal.channels()).max() > 1.0


def test_sensor_delay_is_continuous_between_physics_steps(with_effect) -> None:
    # a fitted delay must be a continuous parameter: 12.5 ms is halfway between 12 and 13 ms
    mid = with_effect("sensor_delay", delay_ms=12.5).channels()
    lo = with_effect("sensor_delay", delay_ms=12.0).channels()
    hi = with_effect("sensor_delay", delay_ms=13.0).channels()
    np.testing.assert_allclose(mid[5:], 0.5 * (lo[5:] + hi[5:]), rtol=1e-9, atol=1e-9)
    assert np.abs(lo - hi).max() > 1e-3


def test_encoder_offset_reads_long_and_the_loop_sees_it(nominal: Run, with_effect) -> None:
    run = with_effect("encoder_offset", muscle=1, offset_mm=6.0)
    np.testing.assert_allclose(run.l[:, 0] - run.true_l[:, 0], 6.0, atol=1e-9)
    np.testing.assert_allclose(run.l[:, 1:], run.true_l[:, 1:], atol=1e-9)
    np.testing.assert_array_equal(nominal.l, nominal.true_l)
    # the stiffness loop closes on the encoder: the muscle pulls harder, the posture moves
    assert run.true_f[-1, 0] > nominal.true_f[-1, 0] + 3.0
    assert abs(run.theta[-1, 0] - nominal.theta[-1, 0]) > 0.01
