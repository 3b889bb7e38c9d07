"""Benchmark of the ros2 backend against the emulator on loopback: one control period, end to end.

    python -m hw_gateway.ros2.bench [--periods 300] [--out ros2_bench.json]

Each period is write (length targets out as CDR over rmw_zenoh keys) + advance (wait for the
robot's next frame) + read (decode, check, convert). Lock-step runs measure the plumbing; the
real-time run shows the robot's period. Prints a table and writes JSON; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import socket
import time
from pathlib import Path

import numpy as np
import zenoh

from hw_gateway.ros2.backend import Ros2Config
from hw_gateway.ros2.emulator import EmulatorSettings, RobotEmulator
from hw_gateway.ros2.node import zenoh_config
from schemas.robots import load_robot

CASES = (("mirror", True), ("sim", True), ("sim", False))


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _run_case(
    robot: str, ep: list[str], twin: str, lockstep: bool, periods: int
) -> dict[str, float]:
    spec = load_robot(robot)
    ns = f"/bench_{twin}_{int(lockstep)}"
    with zenoh.open(zenoh_config("client", ep)) as es:
        settings = EmulatorSettings(robot=robot, twin=twin, lockstep=lockstep, zenoh_connect=ep,
                                    namespace=ns)  # fmt: skip
        emu = RobotEmulator(settings, spec, es).start()
        plant = Ros2Config(zenoh_connect=ep, namespace=ns).build(spec)
        try:
            t0 = time.perf_counter()
            if not (plant.configure().ok and plant.activate().ok):
                raise RuntimeError("the gateway could not activate against the emulator")
            activate_ms = (time.perf_counter() - t0) * 1e3
            l0 = plant.read().reading.length_mm  # type: ignore[union-attr]
            dts, failed = [], 0
            for _ in range(periods):
                t = time.perf_counter()
                ok = plant.write(l0).ok and plant.advance().ok and plant.read().result.ok
                failed += not ok
                dts.append((time.perf_counter() - t) * 1e3)
        finally:
            plant.shutdown()
            emu.stop()
    d = np.array(dts)
    return {"twin": twin, "lockstep": lockstep, "periods": periods, "failed": failed,
            "activate_ms": round(activate_ms, 2), "median_ms": round(float(np.median(d)), 3),
            "p99_ms": round(float(np.percentile(d, 99)), 3), "max_ms": round(float(d.max()), 3),
            "periods_per_s": round(periods / (d.sum() * 1e-3), 1)}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hw_gateway.ros2.bench")
    p.add_argument("--robot", default="elbow1")
    p.add_argument("--periods", type=int, default=300)
    p.add_argument("--out", type=Path, default=Path("ros2_bench.json"))
    a = p.parse_args(argv)
    ep = [_free_endpoint()]
    conf = zenoh_config("router", listen=ep)
    conf.insert_json5("scouting/delay", "0")
    with zenoh.open(conf):
        rows = [_run_case(a.robot, ep, twin, lock, a.periods) for twin, lock in CASES]
    print(f"{'twin':7} {'mode':9} {'median ms':>10} {'p99 ms':>8} {'max ms':>8} {'periods/s':>10}")
    for r in rows:
        mode = "lockstep" if r["lockstep"] else "realtime"
        print(f"{r['twin']:7} {mode:9} {r['median_ms']:>10} {r['p99_ms']:>8} {r['max_ms']:>8} "
              f"{r['periods_per_s']:>10}")  # fmt: skip
    a.out.write_text(json.dumps({"robot": a.robot, "cases": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
