"""``rmae analyze``: the estimator and detector re-run offline on a recording; timeline, plots."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

app = typer.Typer(no_args_is_help=False)


@app.command()
def analyze(
    recording: Annotated[Path, typer.Argument(help="MCAP file from rmae record or rmae sim run")],
    out: Annotated[Path, typer.Option("--out", "-o", help="output folder")],
    robot: Annotated[str | None, typer.Option(help="robot (default: the log's)")] = None,
    model: Annotated[
        Path | None, typer.Option(help="RMAE model file in use from the first frame")
    ] = None,
    log_models: Annotated[
        bool, typer.Option("--log-models/--no-log-models", help="apply the log's model updates")
    ] = True,
    detector_params: Annotated[
        str | None,
        typer.Option(help="JSON object or file of DetectParams fields and verify_timeout_s"),
    ] = None,
    frames: Annotated[
        str, typer.Option(help="auto, all, or answered (the frames the live detector answered)")
    ] = "auto",
    method: Annotated[
        str | None, typer.Option(help="estimator: plain, A, A_prime (default: the log's)")
    ] = None,
    estimate_every: Annotated[int, typer.Option(min=1, help="θ_est on every n-th frame")] = 1,
    rupture_states: Annotated[
        bool, typer.Option("--rupture-states/--no-rupture-states", help="apply recorded verdicts")
    ] = True,
    plots: Annotated[bool, typer.Option("--plots/--no-plots")] = True,
) -> None:
    """Timeline of d_j, flagged muscles and θ_est (JSON + CSV + PNG) from a recorded log."""
    from experiments.analysis import AnalyzeInputError

    if frames not in ("auto", "all", "answered"):
        raise typer.BadParameter(f"{frames!r} is not auto, all or answered", param_hint="--frames")
    if method is not None and method not in ("plain", "A", "A_prime"):
        raise typer.BadParameter(f"{method!r} is not plain, A or A_prime", param_hint="--method")
    try:
        summary = run_analysis(
            recording, out, robot=robot, model=model, detector_params=detector_params,
            frames=frames, method=method, estimate_every=estimate_every,
            rupture_states=rupture_states, plots=plots, log_models=log_models,
        )  # fmt: skip
    except AnalyzeInputError as exc:
        typer.echo(f"rmae analyze: {exc}", err=True)
        raise typer.Exit(2) from None
    _echo(summary)


def run_analysis(recording: Path, out: Path, **kw: Any) -> dict[str, Any]:
    """Everything ``rmae analyze`` does; returns the summary written to DIR/analysis.json."""
    from dataclasses import replace

    from experiments.analysis import (
        AnalyzeInputError,
        compare_detections,
        compare_estimates,
        read_log,
        rerun,
        write_outputs,
    )
    from experiments.analysis.rerun import AnalysisParams, load_model_file, load_params_file

    log = read_log(recording, kw.get("robot"))
    params = AnalysisParams()
    if log.live_threshold is not None:
        params = params.with_overrides({"c_thre": log.live_threshold})
    if kw.get("detector_params"):
        params = params.with_overrides(load_params_file(kw["detector_params"]))
    method = kw.get("method") or log.live_method or params.method
    params = replace(params, method=method, estimate_every=kw.get("estimate_every", 1))  # type: ignore[arg-type]
    fixed = load_model_file(kw["model"], log) if kw.get("model") else None
    a = rerun(log, params, fixed, kw.get("frames", "auto"), kw.get("rupture_states", True),
              kw.get("log_models", True))  # fmt: skip
    if not a.seq:
        raise AnalyzeInputError(f"nothing analysed: {'; '.join(a.warnings()) or 'no frames'}")
    live = compare_detections(a, log.live_anomaly, log.spec.control.period_s)
    summary = {
        "recording": str(recording),
        "robot": a.robot,
        "truncated": log.truncated,
        "frames_in_log": len(log.frames),
        "frames_processed": len(a.seq),
        "frame_choice": a.frame_choice,
        "method": method,
        "params": params.as_dict(),
        "model": str(kw["model"]) if kw.get("model") else "log",
        "log_models": kw.get("log_models", True),
        "warnings": a.warnings(),
        "models_used": a.models_used,
        "rupture_states": a.rupture_states,
        "detections": a.detections(),
        "live": live if log.live_anomaly else None,
        "live_estimates": compare_estimates(a, log.live_estimates),
        "skipped": {**a.skipped, "undecodable": log.undecodable},
    }
    summary["files"] = [
        str(p) for p in write_outputs(out, a, log.spec, summary, kw.get("plots", True))
    ]
    return summary


def _echo(s: dict[str, Any]) -> None:
    typer.echo(
        f"{s['robot']}: {s['frames_processed']} of {s['frames_in_log']} frames "
        f"({s['frame_choice']}), {len(s['models_used'])} models, method {s['method']}, "
        f"C={s['params']['c_thre']}"
    )
    for d in s["detections"]:
        typer.echo(f"  flag at {d['t_s']:9.3f} s (seq {d['seq']}): muscles {d['flagged']}")
    if s["live"] is not None:
        lv = s["live"]
        typer.echo(
            f"  live: {lv['live_detections']} flags; offline {lv['offline_detections']}; "
            f"max {lv['max_frames_apart']} frames apart"
        )
    if s["live_estimates"] is not None:
        le = s["live_estimates"]
        typer.echo(f"  θ_est vs live on {le['frames']} frames: max |Δ| {le['max_abs_rad']:.2e} rad")
    for w in s["warnings"]:
        typer.echo(f"  warning: {w}")
    typer.echo(f"wrote {len(s['files'])} files")


if __name__ == "__main__":
    app()
