"""Sensor-side effects: encoder offset, loadcell bias and gain, and a pure sensor delay.

The encoder offset is seen by the low-level stiffness loop too (it closes on the encoder, as on
hardware); loadcell and delay effects change only what is read.
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from sim_plant.effects import register
from sim_plant.effects.base import Effect, EffectParams, Reading, param

if TYPE_CHECKING:
    import mujoco

    from sim_plant.plant import SimPlant


class EncoderOffsetParams(EffectParams):
    offset_mm: float = param(5.0, "mm", -60.0, 60.0, "added to the true length by the encoder")


@register
class EncoderOffset(Effect):
    """The muscle-length origin is off: l_enc = l_true + l_0 (and the motor loop closes on it)."""

    name = "encoder_offset"
    summary = "muscle-length encoder offset, l_meas = l_true + l0 (the stiffness loop sees it)"
    Params = EncoderOffsetParams
    per_muscle = True

    def on_model(self, model: mujoco.MjModel, plant: SimPlant) -> None:
        for i in self.muscle_indices(plant.spec):
            plant.encoder_offset_mm[i] += float(self.params.offset_mm)  # type: ignore[attr-defined]


class LoadcellBiasParams(EffectParams):
    bias_n: float = param(2.0, "N", -30.0, 30.0, "added to the measured tension")


@register
class LoadcellBias(Effect):
    """A loadcell zero error: only the tension channel of that muscle moves."""

    name = "loadcell_bias"
    summary = "loadcell bias, T_meas = T + b (sensor only)"
    Params = LoadcellBiasParams
    per_muscle = True

    def on_reading(self, reading: Reading, plant: SimPlant) -> Reading:
        f = reading.tension_n.copy()
        f[self.muscle_indices(plant.spec)] += float(self.params.bias_n)  # type: ignore[attr-defined]
        return reading.replace(tension_n=f)


class LoadcellGainParams(EffectParams):
    gain: float = param(1.1, "1", 0.3, 3.0, "factor on the measured tension")


@register
class LoadcellGain(Effect):
    """A loadcell calibration error: the tension reads proportionally high or low."""

    name = "loadcell_gain"
    summary = "loadcell gain, T_meas = g T (sensor only)"
    Params = LoadcellGainParams
    per_muscle = True

    def on_reading(self, reading: Reading, plant: SimPlant) -> Reading:
        f = reading.tension_n.copy()
        f[self.muscle_indices(plant.spec)] *= float(self.params.gain)  # type: ignore[attr-defined]
        return reading.replace(tension_n=f)


class SensorDelayParams(EffectParams):
    delay_ms: float = param(20.0, "ms", 0.0, 200.0, "every sensor reads the plant this long ago")


@register
class SensorDelay(Effect):
    """All sensors lag the plant by a pure delay (bus latency, filtering).

    The raw reading is buffered every physics step and read back by linear interpolation, so
    the delay is a continuous parameter, not a multiple of the control period.
    """

    name = "sensor_delay"
    summary = "pure delay of every sensor channel, y_meas(t) = y(t - tau)"
    Params = SensorDelayParams

    def on_model(self, model: mujoco.MjModel, plant: SimPlant) -> None:
        n = int(float(self.params.delay_ms) * 1e-3 / plant.dt_s) + 3  # type: ignore[attr-defined]
        if not hasattr(self, "_buf") or self._buf.maxlen != n:
            self._buf: deque[tuple[float, np.ndarray]] = deque(maxlen=n)

    def on_reset(self, plant: SimPlant) -> None:
        self._buf.clear()

    def before_step(self, plant: SimPlant) -> None:
        # the physics clock, not plant.time_s: that one moves once per step() call, which may
        # cover many steps; a clock that went back (a reset) starts a new history
        t = float(plant.data.time)
        if self._buf and t <= self._buf[-1][0]:
            self._buf.clear()
        r = plant.raw_reading()
        self._buf.append((t, np.concatenate([r.theta_rad, r.tension_n, r.length_mm])))

    def _at(self, t_s: float, t_now_s: float, now: np.ndarray) -> np.ndarray:
        """The raw channels at ``t_s``, interpolated over the buffer and the present reading."""
        points = [*self._buf, (t_now_s, now)]
        times = [p[0] for p in points]
        if t_s <= times[0]:
            return points[0][1]
        k = int(np.searchsorted(times, t_s))
        if k >= len(times):
            return now
        (t0, y0), (t1, y1) = points[k - 1], points[k]
        w = (t_s - t0) / (t1 - t0) if t1 > t0 else 1.0
        return (1.0 - w) * y0 + w * y1

    def on_reading(self, reading: Reading, plant: SimPlant) -> Reading:
        raw = plant.raw_reading()
        now = np.concatenate([raw.theta_rad, raw.tension_n, raw.length_mm])
        tau_s = float(self.params.delay_ms) * 1e-3  # type: ignore[attr-defined]
        t = float(plant.data.time)
        past = self._at(t - tau_s, t, now)
        D, M = len(raw.theta_rad), len(raw.tension_n)
        # keep what earlier effects changed on top of the raw reading
        y = past + np.concatenate([reading.theta_rad, reading.tension_n, reading.length_mm]) - now
        return reading.replace(
            theta_rad=y[:D].copy(), tension_n=y[D : D + M].copy(), length_mm=y[D + M :].copy()
        )
