"""Runs an experiment over seeds (parallel processes on request); elbow1's writes its report."""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, TypeVar

from experiments.elbow1 import Config, Elbow1
from experiments.report import write_report

T = TypeVar("T")


def _one(args: tuple[int, Config]) -> dict[str, Any]:
    from rmae import blas_threads

    blas_threads(1)
    seed, cfg = args
    return Elbow1(seed, cfg).run()


def run_seeds(
    one: Callable[[T], dict[str, Any]],
    args: list[T],
    jobs: int = 1,
    progress: Callable[[int, int], object] | None = None,
) -> list[dict[str, Any]]:
    """``one`` of each of ``args`` (a picklable top-level function where ``jobs`` > 1), in
    ``jobs`` processes; the results in the order of ``args``."""
    results: list[dict[str, Any]] = []
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for res in pool.map(one, args):
                results.append(res)
                if progress:
                    progress(len(results), len(args))
    else:
        for a in args:
            results.append(one(a))
            if progress:
                progress(len(results), len(args))
    return results


def run_elbow1(
    out_dir: Path,
    cfg: Config,
    seeds: int = 5,
    jobs: int = 1,
    progress: Callable[[int, int], object] | None = None,
) -> dict[str, Any]:
    """Seeds 0 … ``seeds`` − 1, each run with ``cfg``; writes and returns the report's results."""
    t0 = time.perf_counter()
    results = run_seeds(_one, [(s, cfg) for s in range(seeds)], jobs, progress)
    return write_report(out_dir, results, time.perf_counter() - t0, cfg.is_quick)
