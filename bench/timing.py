"""Timing harness and machine description shared by every benchmark figure.

A figure is measured as: ``warmup`` untimed calls, then ``repeats`` timed calls, each timed alone
with ``perf_counter_ns`` (a call is far longer than the clock's resolution), and summarised by the
median and the 99th percentile. The raw samples are kept so bench.json holds every number.
Each call's thread CPU time is recorded too: on a shared, loaded machine the wall time includes
waiting for a core, the CPU time does not, so the two together say what the code costs and what
the machine's load added.
"""

from __future__ import annotations

import os
import platform
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from time import perf_counter_ns, thread_time_ns
from typing import Any

import numpy as np

MIN_REPEATS = 10
_PACKAGES = ("numpy", "torch", "mujoco", "eclipse-zenoh", "scipy", "msgpack", "pydantic")


@dataclass
class Samples:
    """Raw per-call durations in seconds, with the summary statistics the report uses."""

    seconds: list[float] = field(default_factory=list)
    cpu_seconds: list[float] = field(default_factory=list)

    @property
    def median_s(self) -> float:
        return float(np.median(self.seconds))

    @property
    def p99_s(self) -> float:
        return float(np.percentile(self.seconds, 99))

    @property
    def cpu_median_s(self) -> float:
        return float(np.median(self.cpu_seconds))

    def scaled(self, unit_per_s: float) -> list[float]:
        return [s * unit_per_s for s in self.seconds]


def time_calls(
    fn: Callable[[], object], warmup: int, repeats: int, budget_s: float | None = None
) -> Samples:
    """Durations of ``repeats`` calls of ``fn`` after ``warmup`` untimed ones.

    With ``budget_s`` the timed loop stops early once that much time was spent, but never before
    ``MIN_REPEATS`` calls (the slow naive baselines would otherwise dominate a run).
    """
    if repeats < 1 or warmup < 0:
        raise ValueError(f"repeats must be >= 1 and warmup >= 0, got {repeats}, {warmup}")
    for _ in range(warmup):
        fn()
    out = Samples()
    spent = 0
    limit_ns = None if budget_s is None else budget_s * 1e9
    for k in range(repeats):
        c0 = thread_time_ns()
        t0 = perf_counter_ns()
        fn()
        dt = perf_counter_ns() - t0
        out.cpu_seconds.append((thread_time_ns() - c0) * 1e-9)
        out.seconds.append(dt * 1e-9)
        spent += dt
        if limit_ns is not None and spent > limit_ns and k + 1 >= MIN_REPEATS:
            break
    return out


def figure(fast: Samples, baseline: Samples | None, unit_per_s: float) -> dict[str, Any]:
    """The ``{median, p99, baseline_median}`` entry of bench.json in the figure's unit."""
    return {
        "median": fast.median_s * unit_per_s,
        "p99": fast.p99_s * unit_per_s,
        "baseline_median": None if baseline is None else baseline.median_s * unit_per_s,
    }


def raw_entry(
    fast: Samples, baseline: Samples | None, unit_per_s: float, paper: Samples | None = None
) -> dict[str, Any]:
    """Every sample of one figure (fast path, baseline, paper-procedure variant) in its unit."""
    return {
        "paper_variant": None if paper is None else paper.scaled(unit_per_s),
        "paper_variant_median": None if paper is None else paper.median_s * unit_per_s,
        "paper_variant_cpu_median": None if paper is None else paper.cpu_median_s * unit_per_s,
        "n_fast": len(fast.seconds),
        "n_baseline": None if baseline is None else len(baseline.seconds),
        "fast": fast.scaled(unit_per_s),
        "fast_cpu": [c * unit_per_s for c in fast.cpu_seconds],
        "cpu_median": fast.cpu_median_s * unit_per_s,
        "baseline_cpu_median": None if baseline is None else baseline.cpu_median_s * unit_per_s,
        "baseline": None if baseline is None else baseline.scaled(unit_per_s),
        "baseline_p99": None if baseline is None else baseline.p99_s * unit_per_s,
    }


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load_average() -> list[float] | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def machine_info() -> dict[str, Any]:
    """Cores, load, CPU, OS and the versions of everything the figures depend on."""
    import psutil
    import torch

    return {
        "date_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "cores_logical": os.cpu_count(),
        "cores_physical": psutil.cpu_count(logical=False),
        "cores_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "load_average_start": load_average(),
        "memory_total_gib": round(psutil.virtual_memory().total / 2**30, 1),
        "cpu": _cpu_model(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "torch_threads": torch.get_num_threads(),
        "blas_threads_env": {
            k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
        },
        "versions": {name: _version(name) for name in _PACKAGES},
    }
