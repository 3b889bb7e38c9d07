"""Run a twin through held postures with scheduled ruptures and record the bus traffic (MCAP).

Without RMAE the length commands come from the wrapped-route statics of the nominal twin
(``StaticsCommander``): each target posture's l_ref is reached by a linear ramp over ``ramp_s``
and then held. Effects change the twin, not the commands, so a "measured" twin misses where its
physics differ. Every control period records one sensor frame on ``rmae/<robot>/sensors`` and
the command in force on ``rmae/<robot>/command``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from robot.frames import sensor_frame
from robot.postures import sample_postures
from schemas import keys
from schemas.messages import LengthCommand, SensorFrame
from schemas.recording import BusRecorder
from schemas.robot import RobotSpec
from sim_plant.effects import Effect
from sim_plant.plant import NoiseSpec, SimPlant
from sim_plant.statics import StaticsCommander


@dataclass(frozen=True)
class RuptureEvent:
    """Rupture muscle ``number`` of ``kind`` at plant time ``t_s`` (offset for kind b)."""

    number: int
    kind: Literal["a", "b"]
    t_s: float
    offset_mm: float = 0.0


@dataclass
class RunSummary:
    out: str
    robot: str
    frames: int
    duration_s: float
    targets: int
    ruptures: list[dict[str, Any]] = field(default_factory=list)
    final_theta_error_rad: list[float] = field(default_factory=list)


def random_targets(
    spec: RobotSpec, n: int, rng: np.random.Generator, commander: StaticsCommander | None = None
) -> np.ndarray:
    """n postures uniform in the inner 80 % of every joint range that the twin can hold.

    Holdable: the statics need no tension above 80 % of tension_max (on arm5 a few percent of
    the range, the arm raised forward and sideways and turned out, would need more).
    """
    statics = commander or StaticsCommander(spec)
    f_max = 0.8 * spec.control.tension_max_n
    return sample_postures(
        spec, n, rng, accept=lambda theta: bool(statics.tensions_n(theta).max() <= f_max)
    )


def _metadata(plant: SimPlant, events: list[RuptureEvent], seed: int) -> dict[str, str]:
    return {
        "robot": plant.spec.name,
        "seed": str(seed),
        "effects": json.dumps(plant.active_effects()),
        "ruptures": json.dumps([e.__dict__ for e in events]),
        "commands": "wrapped-route statics of the nominal twin",
    }


def run_recording(
    spec: RobotSpec,
    targets: np.ndarray,
    *,
    duration_s: float,
    out: str | Path,
    hold_s: float = 2.0,
    ramp_s: float = 0.5,
    effects: list[Effect] | None = None,
    ruptures: list[RuptureEvent] | None = None,
    noise: NoiseSpec | None = None,
    seed: int = 0,
) -> RunSummary:
    """Hold ``targets`` (K, D) in turn for ``hold_s`` each (cycling) for ``duration_s``."""
    plant = SimPlant(spec, effects=effects, noise=noise, seed=seed)
    commander = StaticsCommander(spec)
    commands = np.array([commander.command_mm(t)[0] for t in targets])
    events = sorted(ruptures or [], key=lambda e: e.t_s)
    pending = list(events)
    period_s = spec.control.period_s
    n_periods = round(duration_s / period_s)
    l_prev = plant.l_ref_mm
    done: list[dict[str, Any]] = []
    with BusRecorder(out, metadata=_metadata(plant, events, seed)) as rec:
        for k in range(n_periods):
            t_s = k * period_s
            while pending and pending[0].t_s <= t_s + 1e-12:
                e = pending.pop(0)
                plant.rupture(e.number, e.kind, offset_mm=e.offset_mm)
                done.append({**e.__dict__, "t_ns": plant.t_ns})
            j, into = divmod(t_s, hold_s)
            j = int(j) % len(targets)
            if into < period_s / 2:
                l_prev = plant.l_ref_mm
            w = min(1.0, (into + period_s) / ramp_s) if ramp_s > 0 else 1.0
            l_ref = l_prev + w * (commands[j] - l_prev)
            r = plant.read()
            rec.write_message(keys.sensors(spec.name), _frame(spec, k, r), r.t_ns)
            plant.set_length_command(l_ref)
            cmd = LengthCommand(
                seq=k,
                answers_seq=k,
                t_ns=r.t_ns,
                l_ref_mm=plant.l_ref_mm.tolist(),
                source="scenario",
            )
            rec.write_message(keys.command(spec.name), cmd, r.t_ns)
            plant.advance_period()
    final = (
        plant.true_joint_angles()
        - targets[int((n_periods * period_s - 1e-9) // hold_s) % len(targets)]
    )
    return RunSummary(
        str(out), spec.name, n_periods, n_periods * period_s, len(targets), done, final.tolist()
    )


def _frame(spec: RobotSpec, seq: int, r: Any) -> SensorFrame:
    return sensor_frame(spec.name, seq, r.t_ns, r.theta_rad, r.tension_n, r.length_mm, "sim")
