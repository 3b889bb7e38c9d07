"""The screen's replay-free columns for sensor-only effects agree with replays of the twin."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.robots import load_robot
from sim_plant.gap import screen as sc
from sim_plant.gap.engine import EngineConfig, TwinEngine
from sim_plant.gap.excitation import ExcitationConfig
from sim_plant.gap.record import record
from sim_plant.gap.select import Candidate

SHORT = ExcitationConfig(trajectories=3, moves_per_trajectory=2)


@pytest.fixture(scope="module")
def engine() -> TwinEngine:
    spec = load_robot("elbow1")
    m = record(spec, [], seed=5, config=SHORT)
    sigma = np.full(spec.D + 2 * spec.M, 0.05)
    return TwinEngine(spec, m, sigma, [0, 1], [2], EngineConfig(screen_trajectories=1))


@pytest.mark.parametrize(
    ("cand", "min_corr"),
    [(Candidate("loadcell_bias", 2), 0.999), (Candidate("loadcell_gain", 1), 0.999),
     (Candidate("sensor_delay"), 0.97)],
)  # fmt: skip
def test_sensor_columns_match_a_replayed_secant(engine, cand, min_corr) -> None:
    base = engine.baseline()
    b = engine._screen_base(base)
    i = None if cand.muscle is None else engine.spec.muscle_index(cand.muscle)
    analytic = sc.sensor_columns(b, cand, i)[:, 0]
    trajs = engine.screen_trajs

    def res(vals: dict[str, float]) -> np.ndarray:
        return engine.residual((cand,), {cand.key: vals}, trajs)

    n0 = engine.evaluations
    replayed = sc.secant_columns(cand, b.r0, res)[:, 0]
    assert engine.evaluations == n0 + 1
    corr = analytic @ replayed / np.linalg.norm(analytic) / np.linalg.norm(replayed)
    assert corr >= min_corr
    assert abs(np.linalg.norm(analytic) / np.linalg.norm(replayed) - 1.0) < 0.1
    # and the screen itself costs no replay for them
    n1 = engine.evaluations
    assert engine.screen(base, cand).replays == 0 and engine.evaluations == n1
