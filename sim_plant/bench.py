"""Speed of a twin: physics steps per second and the real-time factor at its timestep.

The measured loop is what a lock-step gateway does: every control period one new length command,
one period of physics, one sensor read; commands hold random postures (wrapped-route statics).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from schemas.robot import RobotSpec
from sim_plant.plant import SimPlant


@dataclass(frozen=True)
class BenchResult:
    robot: str
    timestep_s: float
    sim_s: float
    steps: int
    wall_s: float
    steps_per_s: float
    real_time_factor: float
    physics_only_steps_per_s: float  # plain step(n) at rest, no commands or reads: the ceiling

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def bench(spec: RobotSpec, sim_s: float = 5.0, repeats: int = 3, seed: int = 0) -> BenchResult:
    """Best of ``repeats`` runs of ``sim_s`` simulated seconds (the machine is shared and noisy)."""
    plant = SimPlant(spec, seed=seed)
    rng = np.random.default_rng(seed)
    lo, hi = np.array(spec.joint_ranges_rad()).T
    periods = max(1, round(sim_s / spec.control.period_s))
    steps_per_period = round(spec.control.period_s / plant.dt_s)
    targets = [plant.hold_command_mm(rng.uniform(lo, hi) * 0.8 + 0.1 * (lo + hi)) for _ in range(8)]
    best = float("inf")
    for _ in range(repeats):
        plant.reset()
        t0 = time.perf_counter()
        for k in range(periods):
            plant.set_length_command(targets[(k * 8) // periods])
            plant.advance_period()
        best = min(best, time.perf_counter() - t0)
    steps = periods * steps_per_period
    sim = steps * plant.dt_s
    raw = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        plant.step(steps)
        raw = min(raw, time.perf_counter() - t0)
    return BenchResult(
        spec.name, plant.dt_s, sim, steps, best, steps / best, sim / best, steps / raw
    )
