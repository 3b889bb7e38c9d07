"""Runs the arm5 experiment: the corrected twin (once), then every seed from the geometric
model and, where the corrected twin is there, every seed again from it; writes the report."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from experiments.arm5.corrected import corrected_samples, find_corrected, summary
from experiments.arm5.report import write_report
from experiments.arm5.seed import Arm5, Config, Samples
from experiments.run import run_seeds


class GapModelError(ValueError):
    """A --gap-model path that is not a gap-find output folder or model file."""


def _one(args: tuple[int, Config, Samples | None]) -> dict[str, Any]:
    from rmae import blas_threads

    blas_threads(1)
    seed, cfg, samples = args
    return Arm5(seed, cfg, samples).run()


def _gap(cfg: Config, out_dir: Path, gap: str | Path | None) -> tuple[dict[str, Any], Path]:
    """Run ``gap find`` into out_dir/gap, or take a folder (or its model.json) it wrote."""
    if gap is None:
        gap_dir = out_dir / "gap"
        doc = find_corrected(cfg, gap_dir)
        return {**doc, "source": "found in this run"}, gap_dir / "model.json"
    path = Path(gap)
    model = path / "model.json" if path.is_dir() else path
    report = model.parent / "report.json"
    if not model.is_file() or not report.is_file():
        raise GapModelError(f"{gap}: needs model.json and report.json of `rmae gap find`")
    doc = summary(json.loads(report.read_text()))
    return {**doc, "source": f"taken from {model.parent}"}, model


def run_arm5(
    out_dir: Path,
    cfg: Config,
    seeds: int = 5,
    jobs: int = 1,
    gap: str | Path | None = None,
    corrected: bool = True,
    progress: Callable[[str], object] | None = None,
) -> dict[str, Any]:
    """Seeds 0 … ``seeds`` − 1; ``gap``: a gap-find folder to take the corrected twin from
    (default: find it here); ``corrected`` False leaves that row out."""
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    extra: dict[str, Any] = {"quick": cfg.is_quick, "config": _config(cfg), "timings_s": {}}
    samples = None
    if corrected:
        extra["gap"], model_json = _gap(cfg, out_dir, gap)
        samples = corrected_samples(model_json, cfg.corrected_programs)
        extra["corrected_samples"] = len(samples[0])
        extra["timings_s"]["corrected_twin"] = time.perf_counter() - t0
        say(f"corrected twin ready ({extra['timings_s']['corrected_twin']:.0f} s)")
    args: list[tuple[int, Config, Samples | None]] = [(s, cfg, None) for s in range(seeds)]
    if samples is not None:
        args += [(s, cfg, samples) for s in range(seeds)]
    done = run_seeds(_one, args, jobs, lambda k, n: say(f"seed run {k}/{n} done"))
    extra["elapsed_s"] = time.perf_counter() - t0
    return write_report(out_dir, done[:seeds], done[seeds:], extra)


def _config(cfg: Config) -> dict[str, Any]:
    """What the report names of the configuration (JSON-able)."""
    d = asdict(cfg)
    init = d["init"]
    return {
        "ol_duration_s": cfg.ol_duration_s,
        "n_targets": cfg.n_targets,
        "eval_move_s": cfg.eval_move_s,
        "detect_elbow_rad": cfg.detect_elbow_rad,
        "init": f"{init['n_samples']} samples, {init['epochs']} epochs",
        "online": d["online"],
        "detect": d["detect"],
        "corrected_programs": cfg.corrected_programs,
    }
