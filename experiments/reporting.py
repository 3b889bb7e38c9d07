"""The one report and plot module: what every writer of results (the demo and scenarios, the
elbow1 experiment, ``rmae analyze``) shares.

matplotlib is set up here alone: imported on first use (a run that writes no plot never loads it)
on the Agg backend, so plots are written to files on machines without a display, from worker
threads and in subprocesses alike. Figures are saved one way (laid out tight, closed after), and
markdown tables and JSON files are written one way.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

DPI = 110  # the resolution of every saved figure unless its writer asks for another


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def subplots(*args: Any, **kw: Any) -> tuple[Any, Any]:
    """A new figure and its axes (``plt.subplots``'s arguments)."""
    return pyplot().subplots(*args, **kw)  # type: ignore[no-any-return]


def save_figure(fig: Any, path: Path, dpi: int = DPI) -> Path:
    """Lays ``fig`` out, writes it to ``path`` and closes it; returns ``path``."""
    with warnings.catch_warnings():
        # a figure too crowded to lay out tight is still saved as it is
        warnings.filterwarnings("ignore", "Tight layout not applied", UserWarning)
        fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def md_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """A markdown table's lines: ``header``, its rule, one line per row. A row shorter than the
    header is filled with empty cells; an empty header cell is the table's corner (``| |``)."""
    n = len(header)
    lines = ["|" + "|".join(f" {c} " if c else " " for c in header) + "|", "|" + "---|" * n]
    for row in rows:
        cells = [*row, *[""] * (n - len(row))]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def seed_stats(values: Iterable[float]) -> dict[str, Any]:
    """``{mean, std, per_seed}`` of one metric over seeds."""
    import numpy as np

    a = np.asarray(list(values), dtype=float)
    return {"mean": float(a.mean()), "std": float(a.std()), "per_seed": a.tolist()}


def write_json(path: Path, data: Any, indent: int | None = None) -> Path:
    """``data`` as JSON in ``path`` (``indent`` None: on one line); returns ``path``."""
    path.write_text(json.dumps(data, indent=indent))
    return path
