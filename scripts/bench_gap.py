"""Identification matrix of the gap workflow: every effect hidden alone (several seeds), none,
and pairs; prints a table, the identification rate and timings, and writes JSON.

    .venv/bin/python scripts/bench_gap.py --robot elbow1 --seeds 2 --jobs 2 --out gap_bench.json

A case counts as identified when the named effects are exactly the hidden ones (or, for the pairs
listed in NOT_SEPARABLE, the other member of the pair) and each hidden parameter is within 10 %.
"""

from __future__ import annotations

import argparse
import json
import time
from multiprocessing import Pool
from typing import Any

from schemas.robots import load_robot
from sim_plant.effects import REGISTRY, make_effect
from sim_plant.gap.find import find
from sim_plant.gap.record import record

# (effect, params) hidden at magnitudes a real robot shows; per-muscle ones get a muscle by seed
TRUTH: dict[str, dict[str, float]] = {
    "routing_friction": {"friction_n": 3.0},
    "capstan_friction": {"mu_theta": 0.15},
    "joint_friction": {"friction_nm": 0.2},
    "joint_damping": {"damping_nms_per_rad": 0.3},
    "elastic_hysteresis": {"force_n": 4.0},
    "stiffness_law": {"k1_scale": 1.3, "k2_scale": 0.8},
    "wrap_radius": {"scale": 1.15},
    "encoder_offset": {"offset_mm": 4.0},
    "loadcell_bias": {"bias_n": 3.0},
    "loadcell_gain": {"gain": 1.1},
    "sensor_delay": {"delay_ms": 15.0},
    "payload_mass": {"mass_kg": 0.4},
}
PAIRS = [("joint_damping", "loadcell_bias"), ("payload_mass", "loadcell_gain")]

# On elbow1 the extensor (#3) runs over the elbow cylinder along the whole range, so its moment
# arm is the constant radius: route friction F there is joint friction F R, exactly. The two
# flexors share the wrap and their moment arms stay within 16 % of proportional over the range,
# so friction on one is friction on the other with a 3-16 % larger force.
NOT_SEPARABLE: dict[str, set[frozenset[str]]] = {
    "elbow1": {
        frozenset({"routing_friction#3", "joint_friction"}),
        frozenset({"routing_friction#1", "routing_friction#2"}),
    },
}


def _key(name: str, muscle: int | None) -> str:
    return name if muscle is None else f"{name}#{muscle}"


def cases(robot: str, seeds: int) -> list[dict[str, Any]]:
    spec = load_robot(robot)
    out: list[dict[str, Any]] = []
    for seed in range(seeds):
        for name, params in TRUTH.items():
            muscle = (
                spec.muscle_numbers[(seed + len(out)) % spec.M]
                if REGISTRY[name].per_muscle
                else None
            )
            out.append({"robot": robot, "seed": 100 + seed, "hidden": [(name, muscle, params)]})
        out.append({"robot": robot, "seed": 100 + seed, "hidden": []})
        for a, b in PAIRS:
            hidden = []
            for k, n in enumerate((a, b)):
                m = spec.muscle_numbers[(seed + k + 1) % spec.M] if REGISTRY[n].per_muscle else None
                hidden.append((n, m, TRUTH[n]))
            out.append({"robot": robot, "seed": 100 + seed, "hidden": hidden})
    return out


def _judge(case: dict[str, Any], doc: dict[str, Any]) -> tuple[bool, str]:
    named = {_key(e["name"], e.get("muscle")): e["params"] for e in doc["effects"]}
    truth = {_key(n, m): p for n, m, p in case["hidden"]}
    if not truth:
        return doc["verdict"] == "none", f"verdict {doc['verdict']}"
    classes = NOT_SEPARABLE.get(case["robot"], set())
    if len(named) != len(truth):
        return False, f"named {sorted(named)}"
    notes = []
    for k, params in truth.items():
        if k in named:
            for p, v in params.items():
                got = named[k].get(p)
                if got is None or abs(got - v) > 0.1 * abs(v):
                    return False, f"{k}.{p} = {got} (hidden {v})"
        else:
            alt = [n for n in named if frozenset({k, n}) in classes]
            if not alt:
                return False, f"named {sorted(named)}"
            notes.append(f"{k} named as {alt[0]} (not separable)")
    return True, "; ".join(notes)


def run_case(case: dict[str, Any]) -> dict[str, Any]:
    spec = load_robot(case["robot"])
    effects = [make_effect(n, **({"muscle": m} if m else {}), **p) for n, m, p in case["hidden"]]
    t0 = time.perf_counter()
    m = record(spec, effects, case["seed"])
    t1 = time.perf_counter()
    doc = find(spec, m)
    ok, why = _judge(case, doc)
    before, after = doc["held_out_gap_before"], doc["held_out_gap_after"]
    return {
        "hidden": [_key(n, mm) for n, mm, _ in case["hidden"]], "seed": case["seed"],
        "verdict": doc["verdict"], "named": [(_key(e["name"], e.get("muscle")), e["params"])
                                             for e in doc["effects"]],
        "identified": ok, "note": why, "held_before": before, "held_after": after,
        "drop": 1 - after / before, "find_s": doc["seconds"], "record_s": t1 - t0,
        "cpu_find_s": doc.get("cpu_seconds"),
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="elbow1")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--only", default="", help="comma-separated effect names to hide (default all)")
    ap.add_argument("--out", default="gap_bench.json")
    args = ap.parse_args()
    todo = cases(args.robot, args.seeds)
    if args.only:
        keep = set(args.only.split(","))
        todo = [c for c in todo if c["hidden"] and {h[0] for h in c["hidden"]} <= keep]
    results = []
    with Pool(args.jobs) as pool:
        for r in pool.imap_unordered(run_case, todo):
            results.append(r)
            ok = "OK " if r["identified"] else "BAD"
            print(f"{'+'.join(r['hidden']) or 'none':42s} seed {r['seed']}  {r['verdict']:11s} "
                  f"{ok} held {r['held_before']:8.2f} -> {r['held_after']:5.2f}  "
                  f"find {r['find_s']:6.1f} s  {r['note']}", flush=True)  # fmt: skip
            with open(args.out, "w") as f:
                json.dump({"robot": args.robot, "results": results}, f, indent=1)
    n_ok = sum(r["identified"] for r in results)
    single = [r for r in results if len(r["hidden"]) == 1]
    summary = {
        "cases": len(results), "identified": n_ok, "rate": n_ok / max(1, len(results)),
        "single_rate": sum(r["identified"] for r in single) / max(1, len(single)),
        "find_s_max": max(r["find_s"] for r in results),
        "find_s_mean": sum(r["find_s"] for r in results) / len(results),
    }  # fmt: skip
    print(json.dumps(summary, indent=1))
    with open(args.out, "w") as f:
        json.dump({"robot": args.robot, "summary": summary, "results": results}, f, indent=1)


if __name__ == "__main__":
    main()
