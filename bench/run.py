"""One benchmark run: every figure of every robot, the bus figures, and the bench.json document.

bench.json layout: ``machine``; ``robots.<name>.<figure>`` = ``{median, p99, baseline_median}``;
top-level ``bus_sensor_to_command_ms`` and ``lockstep_rtf`` = ``{median, p99}`` (null with a
``reason`` when they could not be measured); ``memory`` (RSS per service, MiB); ``weights`` (the
network's size per robot); ``comparison`` (paper, target, speed-ups, met); ``agreement`` (max
|fast − naive| per figure on fresh inputs); ``raw`` (every sample).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import psutil

from bench.core import FIGURES, Plan, make_setup, weights_info
from bench.report import bus_met, compare
from bench.timing import figure, load_average, machine_info, raw_entry
from bench.twin import rtf_figure, twin_runs
from rmae import blas_threads

ROBOTS = ("elbow1", "arm5")
SCHEMA = "rmae-bench/1"


@dataclass(frozen=True)
class Options:
    robots: tuple[str, ...] = ROBOTS
    plan: Plan = field(default_factory=Plan)
    twin_runs: int = 30
    twin_sim_s: float = 1.0
    bus: bool = True
    bus_seconds: float = 10.0

    @classmethod
    def quick(cls, robots: tuple[str, ...] = ROBOTS, bus: bool = True) -> Options:
        """Tiny counts: checks that everything runs, says little about speed."""
        plan = Plan(warmup=2, repeats=5, baseline_budget_s=0.5, train_epochs=1)
        return cls(robots, plan, twin_runs=3, twin_sim_s=0.1, bus=bus, bus_seconds=2.0)


def _robot(robot: str, opts: Options, doc: dict[str, Any], say: Callable[[str], None]) -> None:
    s = make_setup(robot, train_epochs=opts.plan.train_epochs)
    figs: dict[str, Any] = {}
    raw: dict[str, Any] = {}
    agree: dict[str, float | None] = {}
    for name, (measure, unit) in FIGURES.items():
        say(f"{robot}: {name}")
        m = measure(s, opts.plan)
        figs[name] = figure(m.fast, m.baseline, unit)
        raw[name] = raw_entry(m.fast, m.baseline, unit, m.paper_variant)
        agree[name] = m.agreement
    say(f"{robot}: twin_rtf")
    rtf = twin_runs(s.spec, opts.twin_runs, opts.twin_sim_s)
    figs["twin_rtf"] = rtf_figure(rtf)
    raw["twin_rtf"] = {"fast": rtf, "baseline": None, "sim_s_per_run": opts.twin_sim_s}
    doc["robots"][robot] = figs
    doc["comparison"][robot] = {k: compare(k, robot, v) for k, v in figs.items()}
    doc["agreement"][robot] = agree
    doc["weights"][robot] = weights_info(s.model)
    doc["raw"]["robots"][robot] = raw


def _bus(opts: Options, doc: dict[str, Any], say: Callable[[str], None]) -> None:
    if not opts.bus:
        reason = "not measured: the bus run was switched off (--no-bus)"
        result: dict[str, Any] = {
            "bus_sensor_to_command_ms": {"median": None, "p99": None, "reason": reason},
            "lockstep_rtf": {"median": None, "p99": None, "reason": reason},
            "memory": {"services_rss_mib": None, "reason": reason},
            "raw": None,
        }
    else:
        from bench.bus import measure_bus

        say("bus: all services up")
        result = measure_bus(opts.bus_seconds, opts.plan.train_epochs)
    doc["comparison"]["bus"] = {}
    for key in ("bus_sensor_to_command_ms", "lockstep_rtf"):
        fig = dict(result[key])
        n = fig.pop("n", None)
        doc[key] = fig  # {median, p99}, plus a reason where it could not be measured
        doc["comparison"]["bus"][key] = {"met": bus_met(key, fig), "n": n}
    doc["memory"].update(result["memory"])
    doc["raw"]["bus"] = result["raw"]


def run(opts: Options, say: Callable[[str], None] = lambda _m: None) -> dict[str, Any]:
    """Measures everything ``opts`` asks for and returns the bench.json document."""
    # One BLAS and one torch thread: the fastest setting for matrices this small (rmae.threads),
    # and the fair one for the naive baseline (with two threads on a loaded two-core machine
    # torch is 2–30× slower still).
    blas_before = blas_threads(1)
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "machine": {**machine_info(), "blas_threads_default": blas_before, "blas_threads": 1},
        "settings": {**asdict(opts), "robots": list(opts.robots)},
        "robots": {},
        "comparison": {},
        "agreement": {},
        "weights": {},
        "memory": {},
        "raw": {"robots": {}},
    }
    for robot in opts.robots:
        _robot(robot, opts, doc, say)
    doc["memory"]["bench_process_rss_mib"] = psutil.Process().memory_info().rss / 2**20
    _bus(opts, doc, say)
    doc["machine"]["load_average_end"] = load_average()
    return doc
