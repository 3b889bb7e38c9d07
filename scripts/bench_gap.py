"""Identification matrix of the gap workflow: every effect hidden alone (several seeds), none,
and pairs; prints a table, the identification rate and timings, and writes JSON.

    .venv/bin/python scripts/bench_gap.py --robot elbow1 --seeds 2 --jobs 2
    .venv/bin/python scripts/bench_gap.py --robot arm5 --seeds 1 --first-seed 1 --kinds single

Results go to sim_plant/gap/results/<robot>.json unless ``--out`` says otherwise.

The cases and how they are judged (named right, parameters within 10 %, gap closed) live in
``sim_plant.gap.suite``.
"""

from __future__ import annotations

import argparse
import json
from multiprocessing import Pool
from pathlib import Path
from typing import Any

from sim_plant.gap.suite import cases, geometry_pairs, hidden_keys, run_case

RESULTS = Path(__file__).resolve().parents[1] / "sim_plant" / "gap" / "results"


def _kind(case: dict[str, Any]) -> str:
    if case.get("geometry_pair"):
        return "geometry_pair"
    return {0: "none", 1: "single"}.get(len(case["hidden"]), "pair")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="elbow1")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--only", default="", help="comma-separated effect names to hide (default all)")
    ap.add_argument("--first-seed", type=int, default=0, help="skip the seeds before this one")
    ap.add_argument(
        "--kinds",
        default="single,none,pair",
        help="which cases: single, none, pair, geometry_pair (each geometry effect with a "
        "registry effect; comma list)",
    )
    ap.add_argument("--out", default="", help="default sim_plant/gap/results/<robot>.json")
    ap.add_argument(
        "--exclude-hidden",
        action="store_true",
        help="hide each effect and leave it out of the library: the answer must be unexplained",
    )
    ap.add_argument(
        "--exclude-look-alikes",
        action="store_true",
        help="with --exclude-hidden: also leave out the hidden effect's declared look-alikes "
        "(library.SEPARATE_BY), so that no stand-in at the noise stays in the library",
    )
    ap.add_argument(
        "--skip",
        default="",
        help="comma-separated effect names not to run now; unlike --only, the other cases keep "
        "the placement (muscle, point) they have in the whole list",
    )
    ap.add_argument(
        "--resume",
        action="store_true",
        help="keep the results already in --out and run only the cases missing there",
    )
    args = ap.parse_args()
    out = Path(args.out or RESULTS / f"{args.robot}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    kinds = set(args.kinds.split(","))
    todo = [
        c
        for c in cases(
            args.robot,
            args.first_seed + args.seeds,
            args.only.split(",") if args.only else None,
            exclude_hidden=args.exclude_hidden,
            exclude_look_alikes=args.exclude_look_alikes,
        )
        if c["seed"] >= 100 + args.first_seed and _kind(c) in kinds
    ]
    if "geometry_pair" in kinds and not args.exclude_hidden:
        pairs = geometry_pairs(args.robot, args.first_seed + args.seeds)
        only = set(filter(None, args.only.split(",")))
        todo += [
            {**c, "geometry_pair": True}
            for c in pairs
            if c["seed"] >= 100 + args.first_seed
            and (not only or only & {n for n, _m, _p in c["hidden"]})
        ]
    skip = set(filter(None, args.skip.split(",")))
    todo = [c for c in todo if not skip & {n for n, _m, _p in c["hidden"]}]
    results: list[dict[str, Any]] = []
    if args.resume and out.exists():  # the case list is built whole, so placements stay the same
        results = json.loads(out.read_text())["results"]
        done = {(tuple(r["hidden"]), r["seed"]) for r in results}
        todo = [c for c in todo if (tuple(hidden_keys(c)), c["seed"]) not in done]
    with Pool(args.jobs) as pool:
        for r in pool.imap_unordered(run_case, todo):
            results.append(r)
            ok = "OK " if r["identified"] else "BAD"
            closed = ("closed" if r["closed"] else "OPEN  ") if r["hidden"] else "-     "
            if args.exclude_hidden:
                ok = "OK " if r["identified"] and r["right_place"] is not False else "BAD"
                ok += f" {r['outcome']}"
                closed = f"place {r['right_place']!s:5s}"
            print(f"{'+'.join(r['hidden']) or 'none':42s} seed {r['seed']}  {r['verdict']:11s} "
                  f"{ok} held {r['held_before']:8.2f} -> {r['held_after']:5.2f}  "
                  f"{closed} {r['cpu_find_s']:5.1f} CPU-s  {r['note']}", flush=True)  # fmt: skip
            with open(out, "w") as f:
                json.dump({"robot": args.robot, "results": results}, f, indent=1)
    if args.exclude_hidden:
        placed = [r for r in results if r["right_place"] is not None]
        summary = {
            "cases": len(results),
            "unexplained": sum(r["verdict"] == "unexplained" for r in results),
            "look_alike": sum(r.get("outcome") == "look_alike" for r in results),
            "miss": [r["hidden"][0] for r in results if r.get("outcome") == "miss"],
            "effects_above_floor": sum(r["false_effects"] for r in results),
            "right_place": [sum(r["right_place"] for r in placed), len(placed)],
            "cpu_find_s_mean": sum(r["cpu_find_s"] for r in results) / max(1, len(results)),
            "cpu_find_s_max": max((r["cpu_find_s"] for r in results), default=0.0),
        }  # fmt: skip
        print(json.dumps(summary, indent=1))
        with open(out, "w") as f:
            json.dump({"robot": args.robot, "summary": summary, "results": results}, f, indent=1)
        return
    n_ok = sum(r["identified"] for r in results)
    single = [r for r in results if len(r["hidden"]) == 1]
    summary = {
        "cases": len(results), "identified": n_ok, "rate": n_ok / max(1, len(results)),
        "single_rate": sum(r["identified"] for r in single) / max(1, len(single)),
        # misses whose report lists the hidden effect as a look-alike of the one it took
        "missed_but_said_alike": sum(
            1 for r in results if not r["identified"] and r.get("truth_as_look_alike")
        ),
        "gap_closed": sum(r["closed"] for r in results if r["hidden"]),
        "gap_cases": sum(1 for r in results if r["hidden"]),
        "at_floor": sum(r["at_floor"] for r in results),
        "plain_80_where_clearly_above_noise": [
            sum(r["drop"] >= 0.8 for r in results if r["hidden"] and r["clearly_above_noise"]),
            sum(1 for r in results if r["hidden"] and r["clearly_above_noise"]),
        ],
        "find_s_max": max(r["find_s"] for r in results),
        "find_s_mean": sum(r["find_s"] for r in results) / len(results),
        "cpu_find_s_mean": sum(r["cpu_find_s"] for r in results) / len(results),
        "cpu_find_s_max": max(r["cpu_find_s"] for r in results),
    }  # fmt: skip
    print(json.dumps(summary, indent=1))
    with open(out, "w") as f:
        json.dump({"robot": args.robot, "summary": summary, "results": results}, f, indent=1)


if __name__ == "__main__":
    main()
