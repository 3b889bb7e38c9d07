"""The estimator and detector re-run offline on a recorded log, with their own service cores.

``rerun`` feeds the log's events in order to ``services.detector.core.DetectorCore`` and
``services.estimator.core.EstimatorCore`` (the code the live services run): models from the
log's latched ``model`` messages (a model file can be the one to start from, or the only one),
rupture states as recorded, and sensor frames. Which frames: ``"answered"`` takes exactly the
frames the live detector answered (its ``anomaly`` reports name them), so a detector that dropped
frames under load is reproduced as it ran; ``"all"`` takes every recorded frame (what a detector
that never drops would see); ``"auto"`` is ``answered`` when the log has anomaly reports.

Detector parameters default to the live service's (threshold from the log's reports); a JSON file
of ``DetectParams`` fields plus ``verify_timeout_s`` overrides them, so a detector tuned on one
log can be checked on others.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from bus.model_codec import ModelRejectedError, decode_model
from experiments.analysis.log import AnalyzeInputError, RecordedLog
from rmae.errors import RmaeError
from rmae.model import RmaeModel
from rmae.params import DetectParams
from robot.guard import RuptureGuard
from schemas.messages import AnomalyReport, Estimate, ModelUpdate, RuptureState, SensorFrame
from services.detector.core import DetectorCore
from services.estimator.core import EstimatorCore, Method

FrameChoice = Literal["auto", "all", "answered"]
_DETECT_FIELDS = {f.name for f in fields(DetectParams)}


@dataclass(frozen=True)
class AnalysisParams:
    """How the detector and estimator are re-run (the live services' defaults)."""

    detect: DetectParams = field(default_factory=DetectParams)
    verify_timeout_s: float = 15.0
    method: Method = "A_prime"
    estimate_every: int = 1  # θ_est on every n-th processed frame (A' runs a search per frame)
    # the model-free guard beside the learned detector, as live; False: the learned one alone
    guard: bool = True

    def as_dict(self) -> dict[str, Any]:
        return {
            **asdict(self.detect),
            "verify_timeout_s": self.verify_timeout_s,
            "guard": self.guard,
        }

    def with_overrides(self, data: dict[str, Any]) -> AnalysisParams:
        extra = {"verify_timeout_s", "guard"}
        unknown = set(data) - _DETECT_FIELDS - extra
        if unknown:
            raise AnalyzeInputError(
                f"unknown detector parameters {sorted(unknown)}; known: "
                f"{sorted(_DETECT_FIELDS | extra)}"
            )
        guard = data.get("guard", self.guard)
        if not isinstance(guard, bool):
            raise AnalyzeInputError(
                f"detector parameters: guard must be true or false, not {guard!r}"
            )
        det = {k: v for k, v in data.items() if k in _DETECT_FIELDS}
        try:
            detect = replace(self.detect, **det)
        except (TypeError, ValueError) as exc:
            raise AnalyzeInputError(f"detector parameters: {exc}") from None
        vt = float(data.get("verify_timeout_s", self.verify_timeout_s))
        return replace(self, detect=detect, verify_timeout_s=vt, guard=guard)


def load_params_file(text_or_path: str) -> dict[str, Any]:
    """A JSON object, inline or in a file (e.g. an earlier run's ``detector_params.json``)."""
    path = Path(text_or_path)
    try:
        raw = path.read_text() if path.is_file() else text_or_path
        data = json.loads(raw)
    except (OSError, json.JSONDecodeError) as exc:
        raise AnalyzeInputError(f"--detector-params {text_or_path!r}: {exc}") from None
    if not isinstance(data, dict):
        raise AnalyzeInputError("--detector-params must be a JSON object")
    return data


@dataclass
class Analysis:
    """The offline timeline, one row per processed frame."""

    robot: str
    params: AnalysisParams
    frame_choice: str
    t0_ns: int
    seq: list[int] = field(default_factory=list)
    t_ns: list[int] = field(default_factory=list)
    d: list[list[float]] = field(default_factory=list)
    flagged: list[list[int]] = field(default_factory=list)
    theta_est_rad: list[list[float] | None] = field(default_factory=list)
    theta_rad: list[list[float] | None] = field(default_factory=list)
    models_used: list[dict[str, Any]] = field(default_factory=list)
    rupture_states: list[dict[str, Any]] = field(default_factory=list)
    skipped: dict[str, int] = field(default_factory=dict)

    def t_s(self, t_ns: int) -> float:
        return (t_ns - self.t0_ns) * 1e-9

    def warnings(self) -> list[str]:
        out = []
        if self.skipped.get("no_model"):
            first = self.models_used[0] if self.models_used else None
            out.append(
                f"{self.skipped['no_model']} frames came before any model "
                + (f"(the first is v{first['version']}, {first['origin']}, at {first['t_s']} s)"
                   if first else "(the log has none)")
                + ": a recording started after the model was latched misses it; pass --model"
            )  # fmt: skip
        return out

    def detections(self) -> list[dict[str, Any]]:
        return [
            {"t_s": round(self.t_s(t), 6), "t_ns": t, "seq": s, "flagged": f, "d": d}
            for s, t, f, d in zip(self.seq, self.t_ns, self.flagged, self.d, strict=True)
            if f
        ]


def _frames_to_run(log: RecordedLog, choice: FrameChoice) -> tuple[set[int] | None, str]:
    if choice == "all" or (choice == "auto" and not log.live_anomaly):
        return None, "all"
    if not log.live_anomaly:
        raise AnalyzeInputError("--frames answered: the log has no anomaly reports")
    # the live detector reports its first frame, then folds quiet frames into a later report
    # (services/detector/core.py): every frame from its first report to its last was handled
    seqs = [a.answers_seq for a in log.live_anomaly]
    first, last = min(seqs), max(seqs)
    return {f.seq for f in log.frames if first <= f.seq <= last}, "answered"


def rerun(
    log: RecordedLog,
    params: AnalysisParams | None = None,
    model: RmaeModel | None = None,
    frames: FrameChoice = "auto",
    use_rupture_states: bool = True,
    log_models: bool = True,
) -> Analysis:
    """Re-run estimator and detector on ``log``.

    ``model`` is used from the first frame: the model the services had when the recording began
    (a recorder started late misses the latched model), or, with ``log_models=False``, the only
    model (the log's updates ignored).
    """
    p = params or AnalysisParams()
    spec = log.spec
    take, choice = _frames_to_run(log, frames)
    guard = RuptureGuard.for_control(spec.control) if p.guard else RuptureGuard.off()
    det = DetectorCore(spec, p.detect, verify_timeout_s=p.verify_timeout_s, guard=guard)
    est = EstimatorCore(spec, method=p.method)
    out = Analysis(spec.name, p, choice, t0_ns=log.frames[0].t_ns)
    skipped: dict[str, int] = {}
    if model is not None:
        _use_model(det, est, model, out, "file", log.frames[0].t_ns)
    n = 0
    for ev in log.events:
        msg = ev.msg
        if isinstance(msg, ModelUpdate):
            if log_models:
                _apply_update(det, est, msg, out, skipped)
        elif isinstance(msg, RuptureState):
            if use_rupture_states:
                det.on_rupture(msg)
                est.on_rupture(msg)
                out.rupture_states.append(
                    {"t_s": round(out.t_s(msg.t_ns), 6), "version": msg.version,
                     "states": list(msg.states)}
                )  # fmt: skip
        elif isinstance(msg, SensorFrame):
            if take is not None and msg.seq not in take:
                skipped["not_answered_live"] = skipped.get("not_answered_live", 0) + 1
                continue
            report = next(m for m in det.on_frame(msg) if isinstance(m, AnomalyReport))
            if det.detector is None:  # the guard reports from the first frame; d needs a model
                skipped["no_model"] = skipped.get("no_model", 0) + 1
                continue
            theta = _estimate(est, msg) if n % p.estimate_every == 0 else None
            n += 1
            _row(out, msg, report, theta)
    out.skipped = skipped
    return out


def _apply_update(
    det: DetectorCore, est: EstimatorCore, msg: ModelUpdate, out: Analysis, skipped: dict[str, int]
) -> None:
    try:
        model = decode_model(msg, det.spec)
    except ModelRejectedError as exc:
        logging.getLogger("experiments.analysis").warning("model skipped: %s", exc)
        skipped["model_rejected"] = skipped.get("model_rejected", 0) + 1
        return
    _use_model(det, est, model, out, msg.origin, msg.t_ns)


def _use_model(
    det: DetectorCore, est: EstimatorCore, model: RmaeModel, out: Analysis, origin: str, t_ns: int
) -> None:
    if det.on_model(model):
        est.on_model(model)
        out.models_used.append(
            {"version": model.version, "origin": origin, "t_s": round(out.t_s(t_ns), 6)}
        )


def _estimate(est: EstimatorCore, frame: SensorFrame) -> list[float] | None:
    try:
        e = est.on_frame(frame)
    except RmaeError:
        return None
    return None if e is None else list(e.theta_est_rad)


def _row(
    out: Analysis, frame: SensorFrame, report: AnomalyReport, theta: list[float] | None
) -> None:
    out.seq.append(frame.seq)
    out.t_ns.append(frame.t_ns)
    out.d.append([round(float(x), 6) for x in report.d])
    out.flagged.append(list(report.flagged))
    out.theta_est_rad.append(theta)
    out.theta_rad.append(None if frame.theta_rad is None else list(frame.theta_rad))


def load_model_file(path: str | Path, log: RecordedLog) -> RmaeModel:
    try:
        return RmaeModel.load(
            path, expect_robot=log.spec.name, expect_dims=(log.spec.D, log.spec.M)
        )
    except (OSError, RmaeError) as exc:
        raise AnalyzeInputError(f"--model {path}: {exc}") from None


def compare_estimates(analysis: Analysis, live: list[Estimate]) -> dict[str, Any] | None:
    """Offline θ_est against the live estimator's on the frames both have [rad]."""
    by_seq = {e.answers_seq: e.theta_est_rad for e in live}
    diffs = [
        np.abs(np.subtract(est, by_seq[seq]))
        for seq, est in zip(analysis.seq, analysis.theta_est_rad, strict=True)
        if est is not None and seq in by_seq
    ]
    if not diffs:
        return None
    d = np.asarray(diffs)
    # a live service applies a new model or rupture state between frames, so a switch can land
    # a frame apart from the log's order: count the frames that agree as well as the spread
    agree = int((d.max(axis=1) < 1e-4).sum())
    return {"frames": len(diffs), "max_abs_rad": float(d.max()),
            "rms_rad": float(np.sqrt(np.mean(d**2))), "agreeing_frames": agree}  # fmt: skip


def compare_detections(
    analysis: Analysis, live: list[AnomalyReport], period_s: float
) -> dict[str, Any]:
    """Each live flag against the nearest offline flag of the same muscles, in frames."""
    offline = [(t, set(f)) for t, f in zip(analysis.t_ns, analysis.flagged, strict=True) if f]
    rows: list[dict[str, Any]] = []
    aparts: list[float | None] = []
    for rep in (r for r in live if r.flagged):
        same = [t for t, f in offline if f == set(rep.flagged)]
        near = min(same, key=lambda t: abs(t - rep.t_ns)) if same else None
        apart = None if near is None else round(abs(near - rep.t_ns) * 1e-9 / period_s, 3)
        aparts.append(apart)
        rows.append(
            {
                "live_t_s": round(analysis.t_s(rep.t_ns), 6),
                "offline_t_s": None if near is None else round(analysis.t_s(near), 6),
                "flagged": list(rep.flagged),
                "frames_apart": apart,
            }
        )
    known = [x for x in aparts if x is not None]
    worst = max(known) if rows and len(known) == len(aparts) else None
    return {
        "live_detections": len(rows),
        "offline_detections": len(offline),
        "pairs": rows,
        "max_frames_apart": worst,
        "within_one_frame": bool(rows) and worst is not None and worst <= 1.0 + 1e-6
        and len(offline) == len(rows),
    }  # fmt: skip


__all__ = [
    "Analysis",
    "AnalysisParams",
    "compare_detections",
    "compare_estimates",
    "load_model_file",
    "load_params_file",
    "rerun",
]
