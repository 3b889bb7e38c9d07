"""Is the corrected twin useful? RMAE's initial training from samples of the nominal twin and of
the corrected twin, then joint-angle estimation (plain, θ from f and l) on the measured robot's
rest frames, before any online learning. A lower error from the corrected twin says the fix
carries over to what the robot runs on.

Samples are the frames of each twin driven through excitation programs of other seeds, read
through its sensors (so identified sensor effects and geometry are in the samples, as they would
be on the robot).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rmae.estimator import estimate_plain
from rmae.params import InitParams
from rmae.training import train_initial
from robot.geometry import GeometricModel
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


Sampler = Callable[[int, np.random.Generator], tuple[np.ndarray, np.ndarray, np.ndarray]]


def _frames_sampler(samples: tuple[np.ndarray, np.ndarray, np.ndarray]) -> Sampler:
    data = samples

    def sampler(k: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        idx = rng.permutation(len(data[0]))[:k]
        return data[0][idx], data[1][idx], data[2][idx]

    return sampler


def _theta_rmse(
    spec: RobotSpec, sampler: Sampler, m: Measured, params: InitParams, seed: int
) -> float:
    model, _ = train_initial(spec.name, spec.D, spec.M, sampler, params, seed=seed, show_bar=False)
    rest = rest_mask(m.l_ref_mm)
    est = estimate_plain(model, m.tension_n[rest], m.length_mm[rest])
    return float(np.sqrt(np.mean((est - m.theta_rad[rest]) ** 2)))


def rmae_check(
    spec: RobotSpec, corrected: list[Effect], m: Measured, programs: int = 3, seed: int = 0,
    epochs: int = 40, geometric_samples: int = 20_000,
) -> dict[str, float]:  # fmt: skip
    """θ RMSE [rad] on the measured rest frames after initial training from each twin.

    Where the correction includes geometry (``Effect.geometry``: it edits the description), also
    from the geometric model (``robot.geometry``) of the nominal and of the corrected description:
    that is what the learner trains its initial model from (``geometric_samples`` of each)."""
    nominal = twin_samples(spec, [], programs, seed)
    fixed = twin_samples(spec, corrected, programs, seed)
    n = len(nominal[0])
    params = InitParams(n_samples=n, epochs=epochs)
    out: dict[str, float] = {
        "theta_rmse_nominal_rad": _theta_rmse(spec, _frames_sampler(nominal), m, params, seed),
        "theta_rmse_corrected_rad": _theta_rmse(spec, _frames_sampler(fixed), m, params, seed),
        "samples": n,
    }
    geo = [e for e in corrected if e.geometry]
    if geo:
        fixed_spec = spec
        for e in geo:
            fixed_spec = e.on_spec(fixed_spec)
        gp = InitParams(n_samples=geometric_samples, epochs=epochs)
        for tag, s in (("nominal", spec), ("corrected", fixed_spec)):
            rmse = _theta_rmse(s, GeometricModel(s).sample, m, gp, seed)
            out[f"theta_rmse_geometric_{tag}_rad"] = rmse
        out["geometric_samples"] = geometric_samples
    return out
