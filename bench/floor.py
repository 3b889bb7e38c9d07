"""The machine's own floor, measured in the same run as the figures it puts in context.

- ``zenoh_rtt_ms``: raw zenoh, no project code on the path: a client publishes 200-byte payloads
  through a router to a second client in its own process, which puts each one straight back;
  the round trip of each, median and p99.
- ``numpy_chain_us``: per robot, the network's products as a plain numpy chain (six matmuls,
  six bias adds, five tanh on one float32 row, the weights at hand): what one forward pass costs
  without any checking or unit conversion.
- ``physics_period_ms``: per robot, one control period of the twin (a length command, the
  period's physics steps, a read), median over a few hundred periods.
- ``sensor_to_command_ms``: the round trip's median plus the controller's median per-frame work,
  filled in by ``bench.run`` from the bus profile.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np
import zenoh

from bus.router import free_tcp_endpoint
from rmae import RmaeModel
from schemas.robots import load_robot
from sim_plant.plant import SimPlant

PAYLOAD_BYTES = 200
PING, PONG = "floor/ping", "floor/pong"


def _conf(endpoint: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def _echo(endpoint: str) -> None:
    """The second client: every ping straight back as a pong, until stdin closes."""
    with zenoh.open(_conf(endpoint)) as session:
        pub = session.declare_publisher(PONG)
        session.declare_subscriber(PING, lambda s: pub.put(s.payload))
        print("ready", flush=True)
        sys.stdin.read()


def zenoh_rtt(n: int = 2000, timeout_s: float = 60.0) -> dict[str, Any]:
    """Round trips of ``n`` pings, one at a time, through a router in its own process."""
    endpoint = free_tcp_endpoint()
    py = sys.executable
    router = subprocess.Popen(
        [py, "-m", "bus.router", "--listen", endpoint], stdout=subprocess.DEVNULL
    )
    echo = subprocess.Popen(
        [py, "-m", "bench.floor", "--echo", endpoint],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    rtt: list[float] = []
    try:
        assert echo.stdout is not None
        echo.stdout.readline()  # "ready"
        got = threading.Event()
        with zenoh.open(_conf(endpoint)) as session:
            session.declare_subscriber(PONG, lambda _s: got.set())
            pub = session.declare_publisher(PING)
            payload = bytes(PAYLOAD_BYTES)
            end = time.monotonic() + timeout_s
            while len(rtt) < n + 50 and time.monotonic() < end:
                got.clear()
                t0 = time.perf_counter_ns()
                pub.put(payload)
                if got.wait(1.0):
                    rtt.append((time.perf_counter_ns() - t0) * 1e-6)
    finally:
        for p in (echo, router):
            p.terminate()
            p.wait(10)
    kept = rtt[50:]  # the first round trips warm the routes up
    if not kept:
        return {"median": None, "p99": None, "n": 0, "reason": "no round trip came back"}
    return {
        "median": statistics.median(kept),
        "p99": float(np.percentile(kept, 99)),
        "n": len(kept),
    }


def numpy_chain_us(robot: str, calls: int = 3000) -> dict[str, float]:
    spec = load_robot(robot)
    net = RmaeModel.new(spec.name, spec.D, spec.M).net
    W0, b0 = net._variant("ii")
    Ws, bs = [W0, *net.W[1:]], [b0, *net.b[1:]]
    x = np.random.default_rng(0).normal(0.0, 0.3, size=(W0.shape[0],)).astype(np.float32)

    def chain() -> np.ndarray:
        h = x
        for k in range(5):
            h = np.tanh(h @ Ws[k] + bs[k])
        out: np.ndarray = h @ Ws[5] + bs[5]
        return out

    return {"median": _median_us(chain, calls)}


def _median_us(fn: Any, calls: int) -> float:
    for _ in range(200):
        fn()
    times = []
    for _ in range(calls):
        t0 = time.perf_counter_ns()
        fn()
        times.append(time.perf_counter_ns() - t0)
    return float(np.median(times)) * 1e-3


def physics_period_ms(robot: str, periods: int = 300) -> dict[str, float]:
    spec = load_robot(robot)
    plant = SimPlant(spec, seed=0)
    lo, hi = np.array(spec.joint_ranges_rad()).T
    rng = np.random.default_rng(0)
    targets = [plant.hold_command_mm(lo + (hi - lo) * rng.uniform(0.2, 0.8)) for _ in range(4)]
    times = []
    for k in range(periods):
        t0 = time.perf_counter_ns()
        plant.set_length_command(targets[(4 * k) // periods])
        plant.advance_period()  # the period's steps and the read
        times.append(time.perf_counter_ns() - t0)
    return {"median": float(np.median(times)) * 1e-6}


def measure(robots: tuple[str, ...], rtt_n: int = 2000) -> dict[str, Any]:
    return {
        "zenoh_rtt_ms": zenoh_rtt(rtt_n),
        "numpy_chain_us": {r: numpy_chain_us(r) for r in robots},
        "physics_period_ms": {r: physics_period_ms(r) for r in robots},
    }


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--echo":
        _echo(sys.argv[2])
    else:
        print(measure(("elbow1", "arm5"), rtt_n=500))
