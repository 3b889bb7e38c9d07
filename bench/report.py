"""The paper's figures and the targets, the comparison of each measured figure with them, and the
printed table.

Paper figures (Kawaharazuka et al., Chainer): 1.5 ms per inference, 3.0 ms per backpropagation,
method A at ≥ 100 Hz, method A' at ≤ 10 Hz. One online update is N_epoch × ⌈3(N_data+2)/N_batch⌉
backpropagations (40 with the paper's parameters), so its paper equivalent is 40 × 3.0 ms.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from rmae.params import OnlineParams


def update_steps(p: OnlineParams = OnlineParams()) -> int:  # noqa: B008 - frozen dataclass
    return p.epochs * math.ceil(3 * (p.n_data + 2) / p.batch_size)


@dataclass(frozen=True)
class Reference:
    label: str
    paper: float | None  # the paper's figure in this figure's unit (None: the paper gives none)
    paper_text: str
    target: float | dict[str, float]  # per robot where it differs
    target_text: str
    higher_is_better: bool = False


REFERENCES: dict[str, Reference] = {
    "inference_us": Reference("inference [µs]", 1500.0, "1.5 ms", 30.0, "≤ 30 µs"),
    "online_update_ms": Reference(
        "online update [ms]",
        3.0 * update_steps(),
        f"3.0 ms/backprop (×{update_steps()})",
        5.0,
        "≤ 5 ms",
    ),
    "controller_solve_ms": Reference("controller solve [ms]", None, "–", 1.0, "≤ 1 ms"),
    "estimator_a_us": Reference(
        "estimator A [µs]", 1e4, "≥ 100 Hz (≤ 10 ms)", 200.0, "≥ 5 kHz (≤ 200 µs)"
    ),
    "estimator_a_prime_us": Reference(
        "estimator A' [µs]", 1e5, "≤ 10 Hz (≥ 100 ms)", 1000.0, "≥ 1 kHz (≤ 1 ms)"
    ),
    "detector_frame_us": Reference("detector frame [µs]", None, "–", 50.0, "≤ 50 µs"),
    "detector_rebuild_ms": Reference("detector rebuild [ms]", None, "–", 2.0, "≤ 2 ms"),
    "twin_rtf": Reference(
        "twin alone [× real time]",
        None,
        "–",
        {"elbow1": 50.0, "arm5": 20.0},
        "≥ 50× / ≥ 20×",
        higher_is_better=True,
    ),
}
BUS_TARGETS = {
    "bus_sensor_to_command_ms": ("bus sensor→command [ms]", 1.5, 5.0),
    "lockstep_rtf": ("lock-step system [× real time]", 5.0, None),
}
# lock-step per robot; sensor → command also against the floor: median ≤ 2 × (the zenoh round
# trip + the controller's per-frame work), both measured in the same run
LOCKSTEP_TARGETS = {"elbow1": 5.0, "arm5": 3.0}
FLOOR_FACTOR = 2.0


def target_for(name: str, robot: str) -> float | None:
    t = REFERENCES[name].target
    return t.get(robot) if isinstance(t, dict) else t


def _ratio(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or b == 0:
        return None
    return a / b


def compare(name: str, robot: str, fig: dict[str, Any]) -> dict[str, Any]:
    """Speed-ups against the baseline and the paper, and whether the median meets the target."""
    ref, med = REFERENCES[name], fig["median"]
    target = target_for(name, robot)
    if ref.higher_is_better:
        met = None if target is None else med >= target
        vs_base = _ratio(med, fig["baseline_median"])
    else:
        met = None if target is None else med <= target
        vs_base = _ratio(fig["baseline_median"], med)
    return {
        "paper": ref.paper,
        "paper_text": ref.paper_text,
        "target": target,
        "target_text": ref.target_text,
        "met": met,
        "speedup_vs_baseline": vs_base,
        "speedup_vs_paper": _ratio(ref.paper, med),
    }


def _fmt(v: float | None, nd: int = 3) -> str:
    if v is None:
        return "–"
    if v == 0 or 0.01 <= abs(v) < 1e5:
        return f"{v:.{nd}g}" if abs(v) < 1000 else f"{v:.0f}"
    return f"{v:.2e}"


def _yes(met: bool | None) -> str:
    return "–" if met is None else ("yes" if met else "NO")


def rows(doc: dict[str, Any]) -> Iterator[list[str]]:
    """One row of cells per figure (core figures per robot, then the bus figures), as text."""
    for robot, figs in doc["robots"].items():
        for name, fig in figs.items():
            c = doc["comparison"][robot][name]
            raw = doc.get("raw", {}).get("robots", {}).get(robot, {}).get(name, {})
            yield [
                REFERENCES[name].label,
                robot,
                _fmt(fig["median"]),
                _fmt(fig["p99"]),
                _fmt(raw.get("cpu_median")),
                _fmt(fig["baseline_median"]),
                _fmt(c["speedup_vs_baseline"]),
                c["paper_text"],
                _fmt(c["speedup_vs_paper"]),
                c["target_text"],
                _yes(c["met"]),
            ]
    for key, (label, t_med, t_p99) in BUS_TARGETS.items():
        fig = doc.get(key) or {}
        target = f"≥ {t_med}×" if key == "lockstep_rtf" else f"≤ {t_med} / p99 ≤ {t_p99}"
        met = doc["comparison"].get("bus", {}).get(key, {}).get("met")
        shown = _yes(met) if fig.get("median") is not None else "not measured"
        cells = [label, "elbow1", _fmt(fig.get("median")), _fmt(fig.get("p99"))]
        yield [*cells, "–", "–", "–", "–", "–", target, shown]
        floor = (doc.get("floor") or {}).get("sensor_to_command_ms")
        if key == "bus_sensor_to_command_ms" and floor and fig.get("median") is not None:
            ok = fig["median"] <= FLOOR_FACTOR * floor and fig["p99"] <= t_p99
            cells = [f"{label}, against the floor", "elbow1", _fmt(fig["median"]), _fmt(fig["p99"])]
            text = f"≤ {FLOOR_FACTOR:g} × {_fmt(floor)} / p99 ≤ {t_p99}"
            yield [*cells, "–", "–", "–", "–", "–", text, _yes(ok)]
    for robot, fig in (doc.get("lockstep_rtf_by_robot") or {}).items():
        if robot == "elbow1" or robot not in LOCKSTEP_TARGETS:
            continue  # elbow1's is the row above
        t = LOCKSTEP_TARGETS[robot]
        med = fig.get("median")
        cells = ["lock-step system [× real time]", robot, _fmt(med), _fmt(fig.get("p99"))]
        met = None if med is None else med >= t
        yield [*cells, "–", "–", "–", "–", "–", f"≥ {t}×", _yes(met)]


def table(doc: dict[str, Any], console: Console | None = None) -> Table:
    """The printed table: every figure beside the paper's number, the baseline and the target."""
    m = doc["machine"]
    title = (
        f"RMAE bench {m['date_utc']} on {m['cores_logical']} × {m['cpu']}, load "
        f"{m['load_average_start']} (wall median / p99, thread-CPU median; × = speed-up)"
    )
    t = Table(title=title, show_lines=False)
    cols = ("figure", "robot", "median", "p99", "cpu med", "naive", "× naive", "paper", "× paper")
    for col in cols:
        t.add_column(col, justify="left" if col in ("figure", "robot") else "right")
    t.add_column("target")
    t.add_column("met")
    for cells in rows(doc):
        t.add_row(escape(cells[0]), *cells[1:])
    (console or Console(width=160)).print(t)
    return t


def bus_met(key: str, fig: dict[str, Any]) -> bool | None:
    _, t_med, t_p99 = BUS_TARGETS[key]
    if fig.get("median") is None:
        return None
    if key == "lockstep_rtf":
        return bool(fig["median"] >= t_med)
    return bool(fig["median"] <= t_med and (t_p99 is None or fig["p99"] <= t_p99))


def markdown(doc: dict[str, Any]) -> str:
    """The table as Markdown (for the README): wall median / p99, CPU median, baseline, paper."""
    m = doc["machine"]
    lines = [
        f"Measured {m['date_utc']} on {m['cores_logical']} × {m['cpu']} ({m['platform']}), "
        f"load average {m['load_average_start']} at the start, {m.get('load_average_end')} at "
        f"the end; torch {m['versions']['torch']}, numpy {m['versions']['numpy']}, "
        f"MuJoCo {m['versions']['mujoco']}, zenoh {m['versions']['eclipse-zenoh']}.",
        "",
        "| figure | robot | median | p99 | CPU median | naive | × naive | paper | × paper "
        "| target | met |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    lines += ["| " + " | ".join(cells) + " |" for cells in rows(doc)]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    import json
    import sys
    from pathlib import Path

    print(markdown(json.loads(Path(sys.argv[1]).read_text(encoding="utf-8"))), end="")
