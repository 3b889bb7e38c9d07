"""One benchmark run: every figure of every robot, the bus figures, and the bench.json document.

bench.json layout: ``machine``; ``robots.<name>.<figure>`` = ``{median, p99, baseline_median}``;
top-level ``bus_sensor_to_command_ms`` and ``lockstep_rtf`` = ``{median, p99}`` (elbow1's; null
with a ``reason`` when they could not be measured); ``memory`` (RSS per service, MiB);
``weights`` (the network's size per robot); ``comparison`` (paper, target, speed-ups, met, and
the ratios to the floor); ``agreement`` (max |fast − naive| per figure on fresh inputs); ``raw``
(every sample). The bus run of every robot adds ``lockstep_rtf_by_robot`` (``{median, p99}``),
``cpu_per_frame_ms`` (lock-step, ``{total, <process>: …}``) and ``frame_profile`` (per robot and
mode: each process's CPU per frame by leg, and one frame's way from the gateway to the
controller and back); ``floor`` is the machine's own (bench.floor), taken in the same run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import psutil

from bench import floor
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
    core: bool = True  # the core figures (off: the floor and the bus profile alone)
    floor_pings: int = 2000

    @classmethod
    def quick(cls, robots: tuple[str, ...] = ROBOTS, bus: bool = True) -> Options:
        """Tiny counts: checks that everything runs, says little about speed."""
        plan = Plan(warmup=2, repeats=5, baseline_budget_s=0.5, train_epochs=1)
        return cls(
            robots, plan, twin_runs=3, twin_sim_s=0.1, bus=bus, bus_seconds=2.0, floor_pings=200
        )

    @classmethod
    def profile(cls, robots: tuple[str, ...] = ROBOTS, bus_seconds: float = 10.0) -> Options:
        """The floor and the bus run with its frame profile, no core figures."""
        return cls(robots, Plan(train_epochs=2), bus_seconds=bus_seconds, core=False)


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

        say(f"bus: all services up, {', '.join(opts.robots)}")
        result = measure_bus(opts.bus_seconds, opts.plan.train_epochs, opts.robots)
        _by_robot(result.pop("by_robot"), doc)
    doc["comparison"]["bus"] = {}
    for key in ("bus_sensor_to_command_ms", "lockstep_rtf"):
        fig = dict(result[key])
        n = fig.pop("n", None)
        doc[key] = fig  # {median, p99}, plus a reason where it could not be measured
        doc["comparison"]["bus"][key] = {"met": bus_met(key, fig), "n": n}
    doc["memory"].update(result["memory"])
    doc["raw"]["bus"] = result["raw"]


def _by_robot(by_robot: dict[str, Any], doc: dict[str, Any]) -> None:
    """Each robot's lock-step speed, CPU per frame and frame profile."""
    doc["lockstep_rtf_by_robot"] = {r: b["lockstep_rtf"] for r, b in by_robot.items()}
    doc["cpu_per_frame_ms"] = {}
    doc["frame_profile"] = {}
    for robot, b in by_robot.items():
        prof = b.get("profile", {})
        doc["frame_profile"][robot] = prof
        lockstep = prof.get("lockstep", {}).get("cpu_per_frame_ms")
        if lockstep:
            doc["cpu_per_frame_ms"][robot] = {
                "total": lockstep["total"]["total"],
                **{k: v["total"] for k, v in lockstep.items() if k != "total"},
            }
        doc["raw"].setdefault("bus_by_robot", {})[robot] = b.get("raw")


def _controller_work_ms(doc: dict[str, Any], robot: str) -> float | None:
    """The controller's CPU per frame on its legs (receive, decode, core, send), real time."""
    prof = doc.get("frame_profile", {}).get(robot, {}).get("realtime", {})
    row = prof.get("cpu_per_frame_ms", {}).get("controller")
    if not row or "core" not in row:
        return None
    return float(sum(row[k] for k in ("receive", "decode", "core", "send")))


def _floor(opts: Options, doc: dict[str, Any], say: Callable[[str], None]) -> None:
    say("floor: zenoh round trip, numpy chain, one physics period")
    f = floor.measure(opts.robots, rtt_n=opts.floor_pings)
    doc["floor"] = {
        "zenoh_rtt_ms": f["zenoh_rtt_ms"],
        "numpy_chain_us": {r: v["median"] for r, v in f["numpy_chain_us"].items()},
        "physics_period_ms": {r: v["median"] for r, v in f["physics_period_ms"].items()},
        "sensor_to_command_ms": None,
    }


def _against_floor(doc: dict[str, Any]) -> None:
    """The figures as ratios to what this machine can do, measured in the same run."""
    fl = doc["floor"]
    rtt = fl["zenoh_rtt_ms"].get("median")
    work = _controller_work_ms(doc, doc["settings"]["robots"][0])
    if rtt is not None and work is not None:
        fl["sensor_to_command_ms"] = rtt + work
    out: dict[str, Any] = {}
    s2c = doc.get("bus_sensor_to_command_ms", {}).get("median")
    if s2c is not None and fl["sensor_to_command_ms"]:
        out["sensor_to_command_over_floor"] = s2c / fl["sensor_to_command_ms"]
    for robot, rtf in doc.get("lockstep_rtf_by_robot", {}).items():
        period = fl["physics_period_ms"].get(robot)
        if rtf.get("median") and period:
            # the twin alone could run 10 ms / period times real time
            out[f"lockstep_rtf_{robot}_over_physics"] = rtf["median"] / (10.0 / period)
    for robot, figs in doc.get("robots", {}).items():
        chain = fl["numpy_chain_us"].get(robot)
        if chain and figs.get("inference_us", {}).get("median"):
            out[f"inference_{robot}_over_numpy_chain"] = figs["inference_us"]["median"] / chain
    doc["comparison"]["floor"] = out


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
    _floor(opts, doc, say)
    for robot in opts.robots if opts.core else ():
        _robot(robot, opts, doc, say)
    doc["memory"]["bench_process_rss_mib"] = psutil.Process().memory_info().rss / 2**20
    _bus(opts, doc, say)
    _against_floor(doc)
    doc["machine"]["load_average_end"] = load_average()
    return doc
