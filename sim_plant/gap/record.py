"""``rmae gap record``: measured data from a twin with hidden effects, driven by the excitation
program, with sensor noise always on (measured data is never noise-free)."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from schemas.robot import RobotSpec
from sim_plant.effects import Effect
from sim_plant.effects.thermal import TEMPERATURE, warmup_c
from sim_plant.gap.data import Measured
from sim_plant.gap.excitation import Excitation, ExcitationConfig
from sim_plant.plant import NoiseSpec, SimPlant

# encoder, loadcell and motor-encoder noise of the kind the real robot has
MEASURED_NOISE = NoiseSpec(theta_rad=0.002, tension_n=0.5, length_mm=0.1)


@dataclass(frozen=True)
class Session:
    """The room the recording is made in: the elastic elements warm up over the session (motors
    and wires heat), read by a temperature sensor with ``noise_k`` of noise."""

    room_c: float = 25.0
    warmup_k: float = 20.0
    warmup_tau_s: float = 30.0
    noise_k: float = 0.05

    def temperature_c(self, t_s: float) -> float:
        return warmup_c(t_s, self.room_c, self.warmup_k, self.warmup_tau_s)


def record(
    spec: RobotSpec,
    effects: list[Effect],
    seed: int,
    noise: NoiseSpec = MEASURED_NOISE,
    config: ExcitationConfig | None = None,
    session: Session | None = None,
) -> Measured:
    """Run the excitation program once, continuously (no resets between trajectories); the
    session's temperature is fed to effects that read it and recorded with sensor noise."""
    if not (noise.theta_rad > 0 and noise.tension_n > 0 and noise.length_mm > 0):
        raise ValueError("measured data needs sensor noise on every channel")
    session = session or Session()
    prog = Excitation(spec, config).program(seed)
    plant = SimPlant(spec, effects=effects, noise=noise, seed=seed)
    plant.reset(theta_rad=prog.theta_plan_rad[0])
    warm = [e for e in effects if TEMPERATURE in e.inputs]
    T = len(prog.l_ref_mm)
    t_ns = np.empty(T, dtype=np.int64)
    theta = np.empty((T, spec.D))
    tension = np.empty((T, spec.M))
    length = np.empty((T, spec.M))
    temp = np.empty(T)
    for k in range(T):
        temp[k] = session.temperature_c(plant.time_s)
        for e in warm:
            e.set_input(TEMPERATURE, temp[k])
        r = plant.read()
        t_ns[k], theta[k], tension[k], length[k] = r.t_ns, r.theta_rad, r.tension_n, r.length_mm
        plant.set_length_command(prog.l_ref_mm[k])
        plant.advance_period()
    temp += session.noise_k * np.random.default_rng(seed + 7919).standard_normal(T)
    meta = {"program": "gap excitation", "seed": str(seed), "noise": json.dumps(noise.model_dump())}
    return Measured(spec.name, prog.period_s, t_ns, prog.l_ref_mm.copy(), theta, tension, length,
                    list(prog.starts), meta, temp)  # fmt: skip
