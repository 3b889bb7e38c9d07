"""Runs the elbow1 experiment over seeds (parallel processes on request), writes the report."""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from experiments.elbow1 import run_seed
from experiments.report import write_report


def _one(args: tuple[int, bool, dict[str, Any]]) -> dict[str, Any]:
    from rmae import blas_threads

    blas_threads(1)
    seed, quick, options = args
    return run_seed(seed, quick, **options)


def run_elbow1(
    out_dir: Path,
    seeds: int = 5,
    quick: bool = False,
    jobs: int = 1,
    progress: Any = None,
    **options: Any,
) -> dict[str, Any]:
    """``options``: ``run_seed``'s keywords (tension_floor, tension_bound, hold_mm,
    wind, anchor, keep_store, a_prime_start, f_bias_n, online_lr), the same for every seed."""
    t0 = time.perf_counter()
    args = [(s, quick, options) for s in range(seeds)]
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
