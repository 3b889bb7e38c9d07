"""Is the corrected twin useful? RMAE's initial training from samples of the nominal twin and of
the corrected twin, then joint-angle estimation (plain, θ from f and l) on the measured robot's
rest frames, before any online learning. A lower error from the corrected twin says the fix
carries over to what the robot runs on.

Samples are the frames of each twin driven through excitation programs of other seeds, read
through its sensors (so identified sensor effects and geometry are in the samples, as they would
be on the robot).
"""

from __future__ import annotations

import numpy as np

from rmae.estimator import estimate_plain
from rmae.params import InitParams
from rmae.training import train_initial
from schemas.robot import RobotSpec
from sim_plant.effects import Effect
from sim_plant.gap.data import Measured
from sim_plant.gap.excitation import Excitation
from sim_plant.gap.stats import rest_mask
from sim_plant.plant import SimPlant


def twin_samples(
    spec: RobotSpec, effects: list[Effect], programs: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every frame (θ, f, l) of a noise-free twin with ``effects`` driven through ``programs``
    excitation programs (seeds other than the measured one's)."""
    exc = Excitation(spec)
    plant = SimPlant(spec, effects=effects, seed=seed)
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for k in range(programs):
        prog = exc.program(10_000 + seed + k)
        plant.reset(theta_rad=prog.theta_plan_rad[0])
        for l_ref in prog.l_ref_mm:
            r = plant.read()
            rows.append((r.theta_rad, r.tension_n, r.length_mm))
            plant.set_length_command(l_ref)
            plant.advance_period()
    return tuple(np.array([row[k] for row in rows]) for k in range(3))  # type: ignore[return-value]


def _theta_rmse(
    spec: RobotSpec,
    samples: tuple[np.ndarray, np.ndarray, np.ndarray],
    m: Measured,
    params: InitParams,
    seed: int,
) -> float:
    data = samples

    def sampler(k: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        idx = rng.permutation(len(data[0]))[:k]
        return data[0][idx], data[1][idx], data[2][idx]

    model, _ = train_initial(spec.name, spec.D, spec.M, sampler, params, seed=seed, show_bar=False)
    rest = rest_mask(m.l_ref_mm)
    est = estimate_plain(model, m.tension_n[rest], m.length_mm[rest])
    return float(np.sqrt(np.mean((est - m.theta_rad[rest]) ** 2)))


def rmae_check(
    spec: RobotSpec, corrected: list[Effect], m: Measured, programs: int = 3, seed: int = 0,
    epochs: int = 40,
) -> dict[str, float]:  # fmt: skip
    """θ RMSE [rad] on the measured rest frames after initial training from each twin."""
    nominal = twin_samples(spec, [], programs, seed)
    fixed = twin_samples(spec, corrected, programs, seed)
    n = len(nominal[0])
    params = InitParams(n_samples=n, epochs=epochs)
    before = _theta_rmse(spec, nominal, m, params, seed)
    after = _theta_rmse(spec, fixed, m, params, seed)
    return {"theta_rmse_nominal_rad": before, "theta_rmse_corrected_rad": after, "samples": n}
