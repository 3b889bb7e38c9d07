"""Measured data for the gap workflow: sensor frames and the commands answering them.

On disk it is an ordinary bus recording (MCAP): ``SensorFrame`` on ``rmae/<robot>/sensors`` and
``LengthCommand`` on ``rmae/<robot>/command`` whose ``answers_seq`` pairs it with a frame. Where a
trajectory starts is stored in the recording's metadata when the excitation program wrote it;
otherwise the long rests in the commands mark the boundaries. A temperature channel
(``rmae/<robot>/temperature``, JSON ``{"t_ns", "temperature_c"}``) is read where there is one: it
is what temperature-dependent effects are replayed with.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from robot.frames import sensor_frame
from schemas import keys
from schemas.messages import LengthCommand, SensorFrame
from schemas.recording import BusReader, BusRecorder
from schemas.robot import RobotSpec
from sim_plant.gap.stats import GapDataError, rest_mask

TEMPERATURE_ENC = "application/json"


@dataclass
class Measured:
    """Frames k = 0..T-1: what was read at frame k and the command applied after it."""

    robot: str
    period_s: float
    t_ns: np.ndarray  # (T,)
    l_ref_mm: np.ndarray  # (T, M)
    theta_rad: np.ndarray  # (T, D)
    tension_n: np.ndarray  # (T, M)
    length_mm: np.ndarray  # (T, M)
    starts: list[int]
    meta: dict[str, str] = field(default_factory=dict)
    temperature_c: np.ndarray | None = None  # (T,) where the recording has a temperature channel

    @property
    def n_frames(self) -> int:
        return int(self.t_ns.shape[0])

    def channels(self, spec: RobotSpec) -> list[str]:
        th = [f"theta_{j}" for j in spec.joint_names]
        return (
            th + [f"f_{n}" for n in spec.muscle_numbers] + [f"l_{n}" for n in spec.muscle_numbers]
        )

    def values(self) -> np.ndarray:
        """(T, D + 2M) in channel order: θ [rad], f [N], l [mm]."""
        return np.hstack([self.theta_rad, self.tension_n, self.length_mm])

    def bounds(self) -> list[tuple[int, int]]:
        """Half-open frame ranges of the trajectories."""
        ends = [*self.starts[1:], self.n_frames]
        return list(zip(self.starts, ends, strict=True))


def write_measured(
    path: str | Path,
    spec: RobotSpec,
    m: Measured,
    source: Literal["sim", "hw", "replay"] = "sim",
) -> None:
    meta = {**m.meta, "robot": spec.name, "trajectory_starts": json.dumps(m.starts)}
    with BusRecorder(path, metadata=meta) as rec:
        for k in range(m.n_frames):
            t = int(m.t_ns[k])
            frame = sensor_frame(
                spec.name, k, t, m.theta_rad[k], m.tension_n[k], m.length_mm[k], source
            )
            cmd = LengthCommand(
                seq=k, answers_seq=k, t_ns=t, l_ref_mm=m.l_ref_mm[k].tolist(), source="scenario"
            )
            rec.write_message(keys.sensors(spec.name), frame, t)
            rec.write_message(keys.command(spec.name), cmd, t)
            if m.temperature_c is not None:
                doc = {"t_ns": t, "temperature_c": float(m.temperature_c[k])}
                rec.write(temperature_key(spec.name), json.dumps(doc).encode(), TEMPERATURE_ENC, t)


def temperature_key(robot: str) -> str:
    return f"{keys.robot_prefix(robot)}/temperature"


def _temperatures(reader: BusReader, robot: str, t_ns: np.ndarray) -> np.ndarray | None:
    """The temperature channel at the frame times (linear in between), None if there is none."""
    samples = []
    for r in reader.records(temperature_key(robot)):
        try:
            doc = json.loads(r.payload)
            samples.append((int(doc["t_ns"]), float(doc["temperature_c"])))
        except (ValueError, KeyError, TypeError) as exc:
            raise GapDataError(
                f"temperature channel: bad sample {r.payload[:60]!r}: {exc}"
            ) from None
    if not samples:
        return None
    samples.sort()
    ts, vs = np.array([s[0] for s in samples], dtype=float), np.array([s[1] for s in samples])
    if not np.all(np.isfinite(vs)):
        raise GapDataError("temperature channel: values must be finite")
    return np.asarray(np.interp(t_ns.astype(float), ts, vs))


def _starts_from_rest(l_ref: np.ndarray, min_rest_frames: int = 80) -> list[int]:
    """Trajectory starts where the commands begin to move after a long rest."""
    still = rest_mask(l_ref, min_frames=min_rest_frames, settle_frames=0)
    starts = [0]
    for k in range(1, len(still)):
        if still[k - 1] and not still[k] and k - starts[-1] > 2 * min_rest_frames:
            starts.append(max(starts[-1] + 1, k - min_rest_frames))
    return starts


def read_measured(path: str | Path, spec: RobotSpec) -> Measured:
    """Frames with a command answering them, in seq order; raises GapDataError if unusable."""
    reader = BusReader(path)
    frames: dict[int, SensorFrame] = {}
    cmds: dict[int, LengthCommand] = {}
    try:
        for _rec, msg in reader.messages([keys.sensors(spec.name), keys.command(spec.name)], spec):
            if isinstance(msg, SensorFrame):
                frames[msg.seq] = msg
            elif isinstance(msg, LengthCommand):
                cmds[msg.answers_seq] = msg
    except (OSError, ValueError) as exc:
        raise GapDataError(f"measured data {path}: {exc}") from exc
    seqs = sorted(s for s in frames if s in cmds)
    if len(seqs) < 200:
        raise GapDataError(f"measured data {path}: {len(seqs)} frames with commands, need >= 200")
    if any(frames[s].theta_rad is None for s in seqs):
        raise GapDataError(f"measured data {path}: joint angles not measured")
    fr = [frames[s] for s in seqs]
    l_ref = np.array([cmds[s].l_ref_mm for s in seqs])
    t_ns = np.array([f.t_ns for f in fr], dtype=np.int64)
    period = float(np.median(np.diff(t_ns))) * 1e-9
    meta = dict(reader.metadata)
    if "trajectory_starts" in meta:
        seq_index = {s: i for i, s in enumerate(seqs)}
        starts = [seq_index[s] for s in json.loads(meta["trajectory_starts"]) if s in seq_index]
    else:
        starts = _starts_from_rest(l_ref)
    return Measured(
        robot=spec.name, period_s=period, t_ns=t_ns, l_ref_mm=l_ref,
        theta_rad=np.array([f.theta_rad for f in fr], dtype=float),
        tension_n=np.array([f.tension_n for f in fr]),
        length_mm=np.array([f.length_mm for f in fr]),
        starts=starts or [0], meta=meta, temperature_c=_temperatures(reader, spec.name, t_ns),
    )  # fmt: skip
