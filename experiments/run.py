"""Runs the elbow1 experiment over seeds (parallel processes on request), writes the report."""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from experiments.elbow1 import run_seed
from experiments.report import write_report


def _one(args: tuple[int, bool, str, float | None, str, bool, str]) -> dict[str, Any]:
    from rmae import blas_threads

    blas_threads(1)
    return run_seed(*args)


def run_elbow1(
    out_dir: Path,
    seeds: int = 5,
    quick: bool = False,
    jobs: int = 1,
    progress: Any = None,
    tension_floor: str = "zero",
    hold_mm: float | None = None,
    anchor: str = "calibration",
    keep_store: bool = True,
    a_prime_start: str = "substituted",
) -> dict[str, Any]:
    t0 = time.perf_counter()
    args = [
        (s, quick, tension_floor, hold_mm, anchor, keep_store, a_prime_start) for s in range(seeds)
    ]
    results: list[dict[str, Any]] = []
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for res in pool.map(_one, args):
                results.append(res)
                if progress:
                    progress(len(results), seeds)
    else:
        for a in args:
            results.append(_one(a))
            if progress:
                progress(len(results), seeds)
    return write_report(out_dir, results, time.perf_counter() - t0, quick)
