"""The benchmark's own arithmetic: windows, tails, budgets, and the comparison with targets."""

from __future__ import annotations

import pytest

from bench.bus import _summary, _windows_rtf
from bench.report import compare
from bench.timing import MIN_REPEATS, time_calls
from bench.twin import rtf_figure


def test_lockstep_windows_divide_plant_time_by_wall_time() -> None:
    # plant advances 10 ms per frame; wall 2 ms per frame for the first 100 frames, then 5 ms
    frames, wall = [], 0
    for k in range(201):
        frames.append((wall, k * 10_000_000))
        wall += 2_000_000 if k < 100 else 5_000_000
    assert _windows_rtf(frames) == pytest.approx([5.0, 2.0])


def test_slow_tails_point_the_right_way() -> None:
    rtf = [10.0] * 99 + [1.0]
    fig = rtf_figure(rtf)
    assert fig["median"] == 10.0 and fig["p99"] < 10.0 and fig["baseline_median"] is None
    lat = _summary([1.0] * 99 + [50.0], slow_tail_low=False, what="x")
    assert lat["median"] == 1.0 and lat["p99"] > 1.0
    empty = _summary([], slow_tail_low=False, what="commands")
    assert empty["median"] is None and empty["reason"] == "no commands were observed"


def test_budget_stops_early_but_not_before_the_minimum() -> None:
    calls = []
    s = time_calls(lambda: calls.append(1), warmup=3, repeats=1000, budget_s=0.0)
    assert len(s.seconds) == MIN_REPEATS == len(s.cpu_seconds)
    assert len(calls) == 3 + MIN_REPEATS
    with pytest.raises(ValueError):
        time_calls(lambda: None, warmup=0, repeats=0)


def test_comparison_with_paper_and_target() -> None:
    c = compare("inference_us", "elbow1", {"median": 25.0, "p99": 40.0, "baseline_median": 100.0})
    assert c["met"] is True and c["speedup_vs_baseline"] == 4.0 and c["speedup_vs_paper"] == 60.0
    slow = compare("twin_rtf", "arm5", {"median": 15.0, "p99": 9.0, "baseline_median": None})
    assert slow["target"] == 20.0 and slow["met"] is False and slow["speedup_vs_baseline"] is None
