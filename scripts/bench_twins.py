"""Steps per second of both twins at their 1 ms step, against the real-time targets.

Usage: .venv/bin/python scripts/bench_twins.py [--seconds 5] [--repeats 5] [--out bench.json]
Prints a table and writes JSON. Targets (issue 2): elbow1 >= 50x real time, arm5 >= 20x.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from schemas.robots import load_robot  # noqa: E402
from sim_plant.bench import bench  # noqa: E402

TARGETS = {"elbow1": 50.0, "arm5": 20.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="plant seconds per run")
    ap.add_argument("--repeats", type=int, default=5, help="best of this many runs")
    ap.add_argument("--out", type=Path, default=Path("bench_twins.json"))
    args = ap.parse_args()
    rows = []
    for robot, target in TARGETS.items():
        r = bench(load_robot(robot), sim_s=args.seconds, repeats=args.repeats).as_dict()
        r.update(target_real_time_factor=target, meets_target=r["real_time_factor"] >= target)
        rows.append(r)
    print(f"{'robot':8} {'steps/s':>10} {'x real time':>12} {'target':>7}  ok   physics only")
    for r in rows:
        print(
            f"{r['robot']:8} {r['steps_per_s']:10.0f} {r['real_time_factor']:12.1f} "
            f"{r['target_real_time_factor']:7.0f}  {'yes' if r['meets_target'] else 'NO ':3}"
            f"  {r['physics_only_steps_per_s']:10.0f}"
        )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    doc = {
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "load_avg_1min": load,
        "results": rows,
    }
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
