"""Runs the elbow1 experiment over seeds (parallel processes on request), writes the report."""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from experiments.elbow1 import Config, Elbow1
from experiments.report import write_report


def _one(args: tuple[int, Config]) -> dict[str, Any]:
    from rmae import blas_threads

    blas_threads(1)
    seed, cfg = args
    return Elbow1(seed, cfg).run()


def run_elbow1(
    out_dir: Path,
    cfg: Config,
    seeds: int = 5,
    jobs: int = 1,
    progress: Callable[[int, int], object] | None = None,
) -> dict[str, Any]:
    """Seeds 0 … ``seeds`` − 1, each run with ``cfg``; writes and returns the report's results."""
    t0 = time.perf_counter()
    args = [(s, cfg) for s in range(seeds)]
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
    return write_report(out_dir, results, time.perf_counter() - t0, cfg.is_quick)
