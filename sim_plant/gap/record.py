"""``rmae gap record``: measured data from a twin with hidden effects, driven by the excitation
program, with sensor noise always on (measured data is never noise-free)."""

from __future__ import annotations

import json

import numpy as np

from schemas.robot import RobotSpec
from sim_plant.effects import Effect
from sim_plant.gap.data import Measured
from sim_plant.gap.excitation import Excitation, ExcitationConfig
from sim_plant.plant import NoiseSpec, SimPlant

# encoder, loadcell and motor-encoder noise of the kind the real robot has
MEASURED_NOISE = NoiseSpec(theta_rad=0.002, tension_n=0.5, length_mm=0.1)


def record(
    spec: RobotSpec,
    effects: list[Effect],
    seed: int,
    noise: NoiseSpec = MEASURED_NOISE,
    config: ExcitationConfig | None = None,
) -> Measured:
    """Run the excitation program once, continuously (no resets between trajectories)."""
    if not (noise.theta_rad > 0 and noise.tension_n > 0 and noise.length_mm > 0):
        raise ValueError("measured data needs sensor noise on every channel")
    prog = Excitation(spec, config).program(seed)
    plant = SimPlant(spec, effects=effects, noise=noise, seed=seed)
    plant.reset(theta_rad=prog.theta_plan_rad[0])
    T = len(prog.l_ref_mm)
    t_ns = np.empty(T, dtype=np.int64)
    theta = np.empty((T, spec.D))
    tension = np.empty((T, spec.M))
    length = np.empty((T, spec.M))
    for k in range(T):
        r = plant.read()
        t_ns[k], theta[k], tension[k], length[k] = r.t_ns, r.theta_rad, r.tension_n, r.length_mm
        plant.set_length_command(prog.l_ref_mm[k])
        plant.advance_period()
    meta = {"program": "gap excitation", "seed": str(seed), "noise": json.dumps(noise.model_dump())}
    return Measured(spec.name, prog.period_s, t_ns, prog.l_ref_mm.copy(), theta, tension, length,
                    list(prog.starts), meta)  # fmt: skip
