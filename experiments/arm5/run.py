"""Runs the arm5 experiment: the corrected twin (once), then every seed from the geometric
model and, where the corrected twin is there, every seed again from it; writes the report."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path
from typing import Any

from experiments.arm5.corrected import corrected_samples, find_corrected, summary
from experiments.arm5.report import write_report
from experiments.arm5.seed import Arm5, Config, Samples
from experiments.reporting import write_json


class GapModelError(ValueError):
    """A --gap-model path that is not a gap-find output folder or model file."""


def _one(args: tuple[int, Config, Samples | None, Path]) -> dict[str, Any]:
    from rmae import blas_threads

    blas_threads(1)
    seed, cfg, samples, out_dir = args
    res = Arm5(seed, cfg, samples).run()
    write_json(out_dir / "partial" / f"{res['init']}_{seed}.json", res)
    return res


def _gap(cfg: Config, out_dir: Path, gap: str | Path | None) -> tuple[dict[str, Any], Path]:
    """Run ``gap find`` into out_dir/gap, or take a folder (or its model.json) it wrote."""
    if gap is None:
        gap_dir = out_dir / "gap"
        doc = find_corrected(cfg, gap_dir)
        return {**doc, "source": "found in this run"}, gap_dir / "model.json"
    model, report = _gap_files(gap)
    doc = summary(json.loads(report.read_text()))
    return {**doc, "source": f"taken from {model.parent}"}, model


def _gap_files(gap: str | Path) -> tuple[Path, Path]:
    """model.json and report.json of a gap-find folder (or of its model.json's folder)."""
    path = Path(gap)
    model = path / "model.json" if path.is_dir() else path
    report = model.parent / "report.json"
    if not model.is_file() or not report.is_file():
        raise GapModelError(f"{gap}: needs model.json and report.json of `rmae gap find`")
    return model, report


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
    (default: find it here); ``corrected`` False leaves that row out.

    With ``jobs`` > 1 the geometric-model seeds run in worker processes while this process
    finds the corrected twin, whose seeds then join the queue; each finished seed is also
    written to out_dir/partial/ at once, so a run cut short keeps what it did."""
    say = progress or (lambda _msg: None)
    if corrected and gap is not None:
        _gap_files(gap)  # refused before any seed starts: a pool waits for its seeds on the way out
    t0 = time.perf_counter()
    (out_dir / "partial").mkdir(parents=True, exist_ok=True)
    extra: dict[str, Any] = {"quick": cfg.is_quick, "config": _config(cfg), "timings_s": {}}
    with ProcessPoolExecutor(max_workers=jobs) if jobs > 1 else _Inline() as pool:
        futures = [pool.submit(_one, (s, cfg, None, out_dir)) for s in range(seeds)]
        fixed: list[Future[dict[str, Any]]] = []
        if corrected:
            extra["gap"], model_json = _gap(cfg, out_dir, gap)
            samples = corrected_samples(model_json, cfg.corrected_programs)
            extra["corrected_samples"] = len(samples[0])
            extra["timings_s"]["corrected_twin"] = time.perf_counter() - t0
            say(f"corrected twin ready ({extra['timings_s']['corrected_twin']:.0f} s)")
            fixed = [pool.submit(_one, (s, cfg, samples, out_dir)) for s in range(seeds)]
        done = [f.result() for f in futures]
        say(f"{seeds} seeds from the geometric model done ({time.perf_counter() - t0:.0f} s)")
        done_fixed = [f.result() for f in fixed]
    extra["elapsed_s"] = time.perf_counter() - t0
    return write_report(out_dir, done, done_fixed, extra)


def report_from_partial(out_dir: Path, cfg: Config) -> dict[str, Any]:
    """The report from the seeds a run wrote to out_dir/partial/ (a run cut short); the gap
    summary where out_dir/gap/report.json exists. Raises FileNotFoundError with no seed."""
    part = out_dir / "partial"

    def load(init: str) -> list[dict[str, Any]]:
        files = sorted(part.glob(f"{init}_*.json"), key=lambda p: int(p.stem.rsplit("_", 1)[1]))
        return [json.loads(f.read_text()) for f in files]

    seeds, fixed = load("geometric"), load("corrected_twin")
    if not seeds:
        raise FileNotFoundError(f"{part}: no finished seed from the geometric model")
    extra: dict[str, Any] = {"quick": cfg.is_quick, "config": _config(cfg), "timings_s": {}}
    extra["elapsed_s"] = float("nan")  # not known from the files
    extra["from_partial"] = True
    report = out_dir / "gap" / "report.json"
    if report.is_file():
        extra["gap"] = {**summary(json.loads(report.read_text())), "source": "found in this run"}
    return write_report(out_dir, seeds, fixed, extra)


class _Inline:
    """A stand-in for the process pool with ``jobs`` = 1: runs each call when submitted."""

    def __enter__(self) -> _Inline:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def submit(self, fn: Callable[[Any], dict[str, Any]], arg: Any) -> Future[dict[str, Any]]:
        fut: Future[dict[str, Any]] = Future()
        fut.set_result(fn(arg))
        return fut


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
