"""Where one figure's time goes: cProfile over its fast path, top functions by own time.

    python -m bench.profile online_update_ms [--robot arm5] [--calls 200] [--top 15]

For the bus processes use py-spy on the running services (``py-spy record -p PID -f raw``), as
bench/README_PERFORMANCE.md describes; cProfile only sees this process.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
from collections.abc import Callable

import numpy as np
import torch

from bench.core import POOL, Setup, make_setup
from rmae import AnomalyDetector, Controller, OnlineLearner, estimate_a, estimate_a_prime, predict


def _calls(s: Setup) -> dict[str, Callable[[int], object]]:
    """The fast path of each figure as a call on frame ``i`` of the pool."""
    ctl = Controller.from_spec(s.model, s.spec, r=s.r)
    learner = OnlineLearner(s.model.copy(), seed=3)
    det = AnomalyDetector(s.model)
    for i in range(50):
        det.add_sample(s.f[i], s.l[i])
    for i in range(learner.params.n_thre + 1):
        learner.add_sample(s.theta[i], s.f[i], s.l[i])
    prev = np.roll(s.theta, 1, axis=0)
    return {
        "inference_us": lambda i: predict(s.model, "ii", f_n=s.f[i], l_mm=s.l[i]),
        "online_update_ms": lambda i: learner.update(),
        "controller_solve_ms": lambda i: ctl.solve(s.theta[i], s.f[i], s.tau[i]),
        "estimator_a_us": lambda i: estimate_a(s.model, s.f[i], s.l[i], s.r, prev[i]),
        "estimator_a_prime_us": lambda i: estimate_a_prime(s.model, s.f[i], s.l[i], s.r),
        "detector_frame_us": lambda i: det.check(s.f[i], s.l[i]),
        "detector_rebuild_ms": lambda i: det.rebuild(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("figure")
    ap.add_argument("--robot", default="elbow1")
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--top", type=int, default=15)
    args = ap.parse_args()
    torch.set_num_threads(1)
    calls = _calls(make_setup(args.robot, train_epochs=2))
    if args.figure not in calls:
        ap.error(f"figure must be one of {sorted(calls)}")
    fn = calls[args.figure]
    for i in range(10):
        fn(i % POOL)
    prof = cProfile.Profile()
    prof.enable()
    for i in range(args.calls):
        fn(i % POOL)
    prof.disable()
    pstats.Stats(prof).sort_stats("tottime").print_stats(args.top)


if __name__ == "__main__":
    main()
