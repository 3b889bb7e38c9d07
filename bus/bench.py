"""Benchmark of the bus plumbing: codec costs and a sensor → command round trip between processes.

    python -m bus.bench [--robot arm5] [--n 2000] [--out bench.json]

A Python router and an answering service run as separate processes; this process publishes
``SensorFrame``s through ``ServiceBase`` and times until the ``LengthCommand`` answering each one
comes back (both directions fully decoded and checked against the robot). Prints a table and
writes JSON. A measurement, not a test: numbers depend on the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bus.router import free_tcp_endpoint
from bus.service import ServiceBase
from bus.settings import ServiceSettings
from schemas import codec, keys
from schemas.messages import LengthCommand, ModelUpdate, SensorFrame
from schemas.robot import RobotSpec
from schemas.robots import load_robot


def _frame(spec: RobotSpec, seq: int) -> SensorFrame:
    return SensorFrame(
        robot=spec.name,
        seq=seq,
        t_ns=seq * 10_000_000,
        theta_rad=[0.1] * spec.D,
        tension_n=[20.0] * spec.M,
        length_mm=[150.0] * spec.M,
        source="sim",
    )


def _timed(fn: Any, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def codec_costs(spec: RobotSpec, n: int = 2000) -> dict[str, float]:
    """Microseconds per call."""
    frame = _frame(spec, 1)
    payload = codec.encode(frame)
    enc = codec.encoding_for(SensorFrame)
    blob = os.urandom(200_000)
    model = ModelUpdate(
        version=1,
        t_ns=0,
        robot=spec.name,
        D=spec.D,
        M=spec.M,
        r=[1] * spec.M,
        origin="initial",
        blob=blob,
        sha256=ModelUpdate.digest(blob),
    )
    mpayload = codec.encode(model)
    return {
        "encode_sensor_frame_us": _timed(lambda: codec.encode(frame), n),
        "decode_sensor_frame_checked_us": _timed(
            lambda: codec.decode(payload, SensorFrame, key="k", spec=spec, encoding=enc), n
        ),
        "sensor_frame_bytes": float(len(payload)),
        "decode_model_200kB_us": _timed(
            lambda: codec.decode(mpayload, ModelUpdate, key="k", spec=spec), max(1, n // 20)
        ),
    }


class Pong(ServiceBase[ServiceSettings]):
    """Answers every frame with a command (the other process of the round trip)."""

    name = "bench-pong"
    spec_from_bus = False

    def setup(self) -> None:
        assert self.spec is not None
        self.out = self.publisher(keys.command(self.robot), LengthCommand)
        self.subscribe(keys.sensors(self.robot), SensorFrame, self.on_frame)

    def on_frame(self, f: SensorFrame) -> None:
        self.out.put(
            LengthCommand(
                seq=f.seq,
                answers_seq=f.seq,
                t_ns=f.t_ns,
                l_ref_mm=list(f.length_mm),
                source="controller",
            )
        )


class Ping(ServiceBase[ServiceSettings]):
    name = "bench-ping"
    spec_from_bus = False

    def setup(self) -> None:
        self.answers: dict[int, float] = {}
        self.got = threading.Condition()
        self.out = self.publisher(keys.sensors(self.robot), SensorFrame)
        self.subscribe(keys.command(self.robot), LengthCommand, self.on_command)

    def answered(self, seq: int) -> Callable[[], bool]:
        return lambda: seq in self.answers

    def on_command(self, cmd: LengthCommand) -> None:
        with self.got:
            self.answers[cmd.answers_seq] = time.perf_counter()
            self.got.notify_all()


def round_trips(spec: RobotSpec, endpoint: str, n: int) -> list[float]:
    settings = ServiceSettings(robot=spec.name, zenoh_connect=[endpoint])
    out: list[float] = []
    with Ping(settings) as ping:
        ping.set_spec(spec)
        deadline = time.monotonic() + 20
        while not ping.out.matching() and time.monotonic() < deadline:
            time.sleep(0.01)
        for seq in range(n + 50):
            t0 = time.perf_counter()
            ping.out.put(_frame(spec, seq))
            with ping.got:
                ping.got.wait_for(ping.answered(seq), timeout=1.0)
            if seq in ping.answers and seq >= 50:  # the first 50 warm up
                out.append((ping.answers[seq] - t0) * 1e3)
    return out


def _pong_main(robot: str, endpoint: str) -> int:
    service = Pong(ServiceSettings(robot=robot, zenoh_connect=[endpoint]))
    service.set_spec(load_robot(robot))
    return service.run()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bus.bench")
    parser.add_argument("--robot", default="elbow1")
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--pong", metavar="ENDPOINT", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.pong:
        return _pong_main(args.robot, args.pong)
    spec = load_robot(args.robot)
    results: dict[str, Any] = {"robot": spec.name, "D": spec.D, "M": spec.M}
    results.update(codec_costs(spec))
    endpoint = free_tcp_endpoint()
    py = sys.executable
    router = subprocess.Popen(
        [py, "-m", "bus.router", "--listen", endpoint], stdout=subprocess.DEVNULL
    )
    pong = subprocess.Popen(
        [py, "-m", "bus.bench", "--robot", spec.name, "--pong", endpoint],
        stderr=subprocess.DEVNULL,
    )
    try:
        time.sleep(1.0)
        rtt = round_trips(spec, endpoint, args.n)
    finally:
        for p in (pong, router):
            p.terminate()
            p.wait(10)
    q = statistics.quantiles(rtt, n=100) if len(rtt) >= 100 else [float("nan")] * 99
    results.update(
        {
            "round_trips": len(rtt),
            "lost": args.n - len(rtt),
            "rtt_median_ms": statistics.median(rtt) if rtt else float("nan"),
            "rtt_p99_ms": q[98],
            "rtt_max_ms": max(rtt) if rtt else float("nan"),
        }
    )
    width = max(len(k) for k in results)
    for k, v in results.items():
        print(f"{k:<{width}}  {v:.3f}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    if args.out is not None:
        args.out.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
