"""Before and after in the same run: the system with each frame-cost change switched off and on.

    python -m bench.ab [--robot elbow1] [--rounds 3] [--seconds 10] [--out ab.json]
    python -m bench.ab --compare rx          # zenoh's callback and a worker, against a ring channel

Each round runs the whole system in lock-step once per variant, alternately. ``--compare
frame-cost`` (the default): as it was before the frame-cost changes
(``RMAE_ESTIMATOR_A_PRIME_HZ=0``: A' on every frame; ``RMAE_DETECTOR_REPORT_EVERY=1``: a report
per frame), then with the defaults. ``--compare rx``: every subscription decoded in zenoh's
callback and handed to a worker thread (``RMAE_BUS_RX=callback``), then read from a ring channel
by the inbox's own thread (the default). Alternating rounds share the machine's moment, so the
difference is the change, not the load. The one-frame forward pass is timed the same way, in
this process: the batch path it used before, the folded path, and the plain numpy chain.
Prints a table and writes JSON. A measurement, not a test.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.bus import _one, _windows_rtf
from bench.core import make_setup
from rmae import RmaeModel, predict
from rmae.infer import net_inputs, split_out
from schemas.robots import load_robot

COMPARISONS: dict[str, dict[str, dict[str, str]]] = {
    "frame-cost": {
        "before": {"RMAE_ESTIMATOR_A_PRIME_HZ": "0", "RMAE_DETECTOR_REPORT_EVERY": "1"},
        "after": {},
    },
    "rx": {"callback": {"RMAE_BUS_RX": "callback"}, "ring": {}},
}


def system_rounds(
    robot: str, rounds: int, seconds: float, variants: dict[str, dict[str, str]]
) -> dict[str, list[dict[str, Any]]]:
    setup = make_setup(robot, train_epochs=2)
    out: dict[str, list[dict[str, Any]]] = {name: [] for name in variants}
    with tempfile.TemporaryDirectory(prefix="rmae-ab-", ignore_cleanup_errors=True) as tmp:
        for k in range(rounds):
            for name, env in variants.items():
                where = Path(tmp) / f"{name}-{k}"
                where.mkdir()
                probe, info = _one(robot, setup, True, seconds, where, env)
                cpu = info["cpu_per_frame_ms"]
                out[name].append(
                    {
                        "lockstep_rtf": float(np.median(_windows_rtf(probe.frames))),
                        "cpu_per_frame_ms": {p: row["total"] for p, row in cpu.items()},
                        "load": info["machine_load"],
                    }
                )
                print(f"{robot} round {k + 1} {name}: {out[name][-1]}", flush=True)
    return out


def forward_pass(robot: str, calls: int = 3000, rounds: int = 5) -> dict[str, float]:
    """Median µs of one frame's h_dec(h_enc,ii(f, l)): the batch path, the folded path, and the
    numpy chain of the same products, alternately."""
    spec = load_robot(robot)
    m = RmaeModel.new(spec.name, spec.D, spec.M)
    net = m.net
    rng = np.random.default_rng(0)
    f, l = 30.0 + rng.normal(0, 5, spec.M), rng.normal(0, 20, spec.M)
    W0, b0 = net._variant("ii")
    Ws, bs = [W0, *net.W[1:]], [b0, *net.b[1:]]
    x = np.concatenate((f / 200.0, l / 100.0)).astype(np.float32)

    def batch_path() -> object:
        a, c, single = net_inputs(m, "ii", None, f, l)
        return split_out(net, net.decode(net.encode_parts("ii", a, c)), single)

    def folded() -> object:
        return predict(m, "ii", f_n=f, l_mm=l)

    def chain() -> object:
        h = x
        for k in range(5):
            h = np.tanh(h @ Ws[k] + bs[k])
        return h @ Ws[5] + bs[5]

    fns = {"batch_path": batch_path, "folded": folded, "numpy_chain": chain}
    for fn in fns.values():
        for _ in range(200):
            fn()
    # call by call in turn: the three share every moment of the machine (whose speed can drift
    # 2x within minutes on a shared host), so their ratio is the code's, not the moment's
    times: dict[str, list[int]] = {k: [] for k in fns}
    for _ in range(rounds * calls):
        for name, fn in fns.items():
            t0 = time.perf_counter_ns()
            fn()
            times[name].append(time.perf_counter_ns() - t0)
    return {k: float(np.median(v)) * 1e-3 for k, v in times.items()}


def _median(runs: list[dict[str, Any]], key: str, proc: str | None = None) -> float:
    vals = [r[key] if proc is None else r[key].get(proc, float("nan")) for r in runs]
    return float(np.median(vals))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="elbow1")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--compare", choices=sorted(COMPARISONS), default="frame-cost")
    args = ap.parse_args()
    variants = COMPARISONS[args.compare]
    doc: dict[str, Any] = {"robot": args.robot, "compare": args.compare, "forward_pass_us": {}}
    for robot in ("elbow1", "arm5"):
        doc["forward_pass_us"][robot] = forward_pass(robot)
        fp = doc["forward_pass_us"][robot]
        ratio = fp["folded"] / fp["numpy_chain"]
        print(f"forward pass {robot} [µs]: {fp}; folded / chain {ratio:.2f}", flush=True)
    doc["system"] = system_rounds(args.robot, args.rounds, args.seconds, variants)
    runs = doc["system"]
    procs = sorted(runs[list(variants)[-1]][0]["cpu_per_frame_ms"])
    print(f"\n{args.robot}, lock-step, median of {args.rounds} alternating rounds")
    print(f"{'':22s}" + "".join(f"{v:>10s}" for v in variants))
    print(
        f"{'lock-step × real time':22s}"
        + "".join(f"{_median(runs[v], 'lockstep_rtf'):10.2f}" for v in variants)
    )
    for p in procs:
        print(
            f"{p + ' [ms/frame]':22s}"
            + "".join(f"{_median(runs[v], 'cpu_per_frame_ms', p):10.3f}" for v in variants)
        )
    if args.out is not None:
        args.out.write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
