"""The frame profile: each process's CPU per frame by leg, and one frame's way across processes.

The services book their CPU by leg and, with ``RMAE_TRACE_FRAMES`` set, stamp each frame's legs
on the system-wide monotonic clock (``bus.profile``); both come back in their status replies.
This module asks every service for them at the start and the end of a measuring window and
turns the difference into ``frame_profile``:

- ``cpu_per_frame_ms``: per process, CPU per plant frame, total (from the OS) and by leg
  (receive, decode, core, send, summed over topics; ``other`` is what the legs do not cover:
  zenoh's own threads, status, liveliness, GC);
- ``timeline_ms``: per leg of the sensor → command path, the median and p99 time from the
  gateway's publish of a frame to each stamp, over the frames every stamp was seen for;
- ``waits_ms``: the same path as consecutive legs (gateway → router → controller callback →
  worker → command → gateway), median and p99.
"""

from __future__ import annotations

import collections
import itertools
from typing import Any

import numpy as np
import zenoh

from schemas import codec, keys
from schemas.messages import Status

# the bus name of each launched process (the launcher names the gateway by its profile)
BUS_NAME = {"gateway-sim": "gateway", "model-store": "model_store"}

# the sensor → command path, in order: (process, topic, leg)
PATH = (
    ("gateway", "sensors", "send"),
    ("controller", "sensors", "rx"),
    ("controller", "sensors", "core"),
    ("controller", "command", "send"),
    ("controller", "sensors", "done"),
    ("gateway", "command", "rx"),
    ("gateway", "command", "core"),
)


def fetch(session: zenoh.Session, robot: str, names: list[str]) -> dict[str, dict[str, Any]]:
    """``detail["profile"]`` of each named process that answered its status."""
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        for _ in range(3):  # a status is answered on a worker: a loaded moment may miss one
            profile = _profile(session, keys.status(robot, BUS_NAME.get(name, name)))
            if profile is not None:
                out[name] = profile
                break
    return out


def _profile(session: zenoh.Session, key: str) -> dict[str, Any] | None:
    for reply in session.get(key, timeout=3.0):
        ok = getattr(reply, "ok", None)
        if ok is not None:
            status = codec.decode(ok.payload.to_bytes(), Status, key=str(ok.key_expr))
            profile = status.detail.get("profile")
            return profile if isinstance(profile, dict) else None
    return None


def _by_kind(legs: dict[str, dict[str, float]]) -> dict[str, float]:
    """CPU ms summed over topics per leg kind; core = handle − send."""
    kinds: collections.defaultdict[str, float] = collections.defaultdict(float)
    for name, v in legs.items():
        kinds[name.rsplit(":", 1)[-1]] += v["cpu_ms"]
    return {
        "receive": kinds["receive"],
        "decode": kinds["decode"],
        "core": max(kinds["handle"] - kinds["send"], 0.0),
        "send": kinds["send"],
    }


def cpu_per_frame(
    before: dict[str, dict[str, Any]],
    after: dict[str, dict[str, Any]],
    os_cpu_s: dict[str, float],
    frames: int,
) -> dict[str, dict[str, float]]:
    """Per process: total CPU per frame (the OS's) and its split by leg [ms]."""
    out: dict[str, dict[str, float]] = {}
    n = max(frames, 1)
    for name, cpu_s in os_cpu_s.items():
        row: dict[str, float] = {"total": cpu_s * 1e3 / n}
        if name in after and name in before:  # a split needs both ends of the window
            legs_before = before[name].get("legs", {})
            delta = {
                k: {"cpu_ms": v["cpu_ms"] - legs_before.get(k, {"cpu_ms": 0.0})["cpu_ms"]}
                for k, v in after[name]["legs"].items()
            }
            split = {k: v / n for k, v in _by_kind(delta).items()}
            row.update(split)
            row["other"] = max(row["total"] - sum(split.values()), 0.0)
        out[name] = row
    out["total"] = {"total": sum(r["total"] for r in out.values())}
    return out


def _stats(values: list[float]) -> dict[str, float | int | None]:
    if not values:
        return {"median": None, "p99": None, "n": 0}
    return {
        "median": float(np.median(values)),
        "p99": float(np.percentile(values, 99)),
        "n": len(values),
    }


def timeline(profiles: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """One frame's way along ``PATH``: time from the gateway's publish to each stamp, and the
    consecutive waits, over the frames for which every stamp of the path was kept."""
    stamps: dict[tuple[str, str, str], dict[int, int]] = collections.defaultdict(dict)
    for name, prof in profiles.items():
        proc = BUS_NAME.get(name, name)
        for topic, leg, frame, t_ns in prof.get("stamps", []):
            stamps[(proc, topic, leg)].setdefault(int(frame), int(t_ns))
    seen = [stamps.get(step, {}) for step in PATH]
    frames = set(seen[0]).intersection(*map(set, seen[1:])) if all(seen) else set()
    label = [f"{p}:{t}:{leg}" for p, t, leg in PATH]
    since_publish: dict[str, list[float]] = {x: [] for x in label[1:]}
    waits: dict[str, list[float]] = {f"{a} → {b}": [] for a, b in itertools.pairwise(label)}
    for fr in sorted(frames):
        t = [s[fr] for s in seen]
        for k in range(1, len(t)):
            since_publish[label[k]].append((t[k] - t[0]) * 1e-6)
            waits[f"{label[k - 1]} → {label[k]}"].append((t[k] - t[k - 1]) * 1e-6)
    return {
        "frames": len(frames),
        "since_publish_ms": {k: _stats(v) for k, v in since_publish.items()},
        "waits_ms": {k: _stats(v) for k, v in waits.items()},
    }
