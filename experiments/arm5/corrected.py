"""The corrected twin of the arm5 experiment's extra row: ``rmae gap find`` on a recording of the
hidden effects, then samples of the twin it corrected for RMAE's initial training.

The recording is ``rmae gap record``'s (the excitation program, the measured sensor noise);
``find`` is told nothing about the hidden effects. The samples are the frames of the corrected
twin, noise-free, driven through excitation programs of other seeds and read through its
sensors (``sim_plant.gap.useful.twin_samples``), so identified sensor effects such as encoder
offsets are in them as they would be on the robot.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from experiments.arm5.seed import Config, Samples, hidden_effects
from schemas.robots import load_robot
from sim_plant.gap.find import find
from sim_plant.gap.model_file import load_model
from sim_plant.gap.record import record
from sim_plant.gap.useful import twin_samples

RECORD_SEED = 100  # the recording's excitation program and noise (the suite's first seed)


def find_corrected(cfg: Config, gap_dir: Path) -> dict[str, Any]:
    """Record the hidden effects, run the gap workflow into ``gap_dir`` (report.json, report.md,
    model.json); returns what the experiment's results keep of it."""
    spec = load_robot("arm5")
    t0 = time.perf_counter()
    measured = record(spec, hidden_effects(cfg.hidden), seed=RECORD_SEED)
    doc = find(spec, measured, gap_dir)
    return summary(doc, time.perf_counter() - t0)


def summary(doc: dict[str, Any], seconds: float | None = None) -> dict[str, Any]:
    """The found effects, the verdict and the held-out gap before and after, from report.json."""
    found = doc["effects"] or doc["partial"]
    return {
        "verdict": doc["verdict"],
        "found": [
            {k: e[k] for k in ("name", "muscle", "where", "params") if k in e} for e in found
        ],
        "held_out_gap_before": doc["held_out_gap_before"],
        "held_out_gap_after": doc["held_out_gap_after"],
        "seconds": doc["seconds"] if seconds is None else seconds,
    }


def corrected_samples(model_json: Path, programs: int, seed: int = 0) -> Samples:
    """(θ, f, l) rows of the twin in ``model_json`` over ``programs`` excitation programs."""
    spec, effects = load_model(model_json)
    theta, f, l = twin_samples(spec, effects, programs, seed)
    return np.asarray(theta), np.asarray(f), np.asarray(l)
