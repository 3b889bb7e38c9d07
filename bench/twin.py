"""The twin alone: real-time factor of SimPlant at its 1 ms step, as many short runs.

Each run is sim_plant.bench.bench (the lock-step gateway's loop: one length command, one control
period of physics, one sensor read) with one repeat, so every run's wall time is one sample;
the figure's median is the median real-time factor and its p99 the factor of the slowest 1 %
(the 1st percentile of the factor), which is what a lock-step run has to live with.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from schemas.robot import RobotSpec
from sim_plant.bench import bench


def twin_runs(spec: RobotSpec, runs: int, sim_s: float) -> list[float]:
    """Real-time factors of ``runs`` runs of ``sim_s`` plant seconds (after one warm-up run)."""
    bench(spec, sim_s=sim_s, repeats=1, seed=0)
    return [bench(spec, sim_s=sim_s, repeats=1, seed=k + 1).real_time_factor for k in range(runs)]


def rtf_figure(rtf: list[float]) -> dict[str, Any]:
    """``{median, p99, baseline_median}`` in × real time (no naive baseline applies)."""
    return {
        "median": float(np.median(rtf)),
        "p99": float(np.percentile(rtf, 1)),  # the slow tail: 99 % of runs were at least this fast
        "baseline_median": None,
    }
