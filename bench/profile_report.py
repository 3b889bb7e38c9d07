"""The frame profile and the floor as tables: printed by ``rmae bench`` and as Markdown.

python -m bench.profile_report bench.json     # the Markdown tables, from a bench.json
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from rich.console import Console
from rich.table import Table

LEGS = ("total", "receive", "decode", "core", "send", "other")


def _f(v: float | None, nd: int = 3) -> str:
    return "–" if v is None else f"{v:.{nd}g}"


def floor_rows(doc: dict[str, Any]) -> Iterator[list[str]]:
    fl = doc.get("floor")
    if not fl:
        return
    rtt = fl["zenoh_rtt_ms"]
    yield ["zenoh round trip [ms]", "–", _f(rtt.get("median")), _f(rtt.get("p99"))]
    yield ["sensor → command floor [ms]", "elbow1", _f(fl.get("sensor_to_command_ms")), "–"]
    for robot, v in fl["numpy_chain_us"].items():
        yield ["numpy chain of the network [µs]", robot, _f(v), "–"]
    for robot, v in fl["physics_period_ms"].items():
        yield ["one physics period [ms]", robot, _f(v), "–"]
    for name, v in doc.get("comparison", {}).get("floor", {}).items():
        yield [name.replace("_", " "), "–", _f(v), "–"]


def cpu_rows(doc: dict[str, Any]) -> Iterator[list[str]]:
    """Per robot, mode and process: CPU per frame by leg [ms]."""
    for robot, modes in doc.get("frame_profile", {}).items():
        for mode, prof in modes.items():
            for proc, row in prof.get("cpu_per_frame_ms", {}).items():
                yield [robot, mode, proc, *(_f(row.get(k)) for k in LEGS)]


def wait_rows(doc: dict[str, Any]) -> Iterator[list[str]]:
    """Per robot and mode: one frame's way, leg by leg, median and p99 [ms]."""
    for robot, modes in doc.get("frame_profile", {}).items():
        for mode, prof in modes.items():
            tl = prof.get("timeline", {})
            for leg, st in tl.get("waits_ms", {}).items():
                yield [robot, mode, leg, _f(st.get("median")), _f(st.get("p99"))]


def print_tables(doc: dict[str, Any], console: Console | None = None) -> None:
    con = console or Console(width=160)
    t = Table(title="The machine's floor, and the figures as ratios to it")
    for col in ("figure", "robot", "median", "p99"):
        t.add_column(col, justify="left" if col in ("figure", "robot") else "right")
    for cells in floor_rows(doc):
        t.add_row(*cells)
    con.print(t)
    t = Table(title="CPU per plant frame by process and leg [ms] (other: zenoh's threads, GC)")
    for col in ("robot", "mode", "process", *LEGS):
        t.add_column(col, justify="left" if col in ("robot", "mode", "process") else "right")
    for cells in cpu_rows(doc):
        t.add_row(*cells)
    con.print(t)
    t = Table(title="One frame's way: gateway → controller → gateway, by leg [ms]")
    for col in ("robot", "mode", "leg", "median", "p99"):
        t.add_column(col, justify="right" if col in ("median", "p99") else "left")
    for cells in wait_rows(doc):
        t.add_row(*cells)
    con.print(t)


def markdown(doc: dict[str, Any]) -> str:
    def table(head: tuple[str, ...], rows: Iterator[list[str]]) -> list[str]:
        out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        return out + ["| " + " | ".join(r) + " |" for r in rows]

    lines = table(("figure", "robot", "median", "p99"), floor_rows(doc)) + [""]
    lines += table(("robot", "mode", "process", *LEGS), cpu_rows(doc)) + [""]
    lines += table(("robot", "mode", "leg", "median", "p99"), wait_rows(doc))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    import json
    import sys
    from pathlib import Path

    print(markdown(json.loads(Path(sys.argv[1]).read_text(encoding="utf-8"))), end="")
