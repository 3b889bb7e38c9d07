"""DIR/summary.json: a scenario run's numbers, from its record and the services' last statuses.

It has exactly the structure the project documents for ``rmae demo``::

    {"robot", "rupture": {"muscle", "injected", "verdict", "detected_at_s", "verified_at_s"},
     "timeline": [{"t_s", "service", "event", "detail"}], "rupture_state_version_seen",
     "rmse_control_rad": {"before_rupture", "after_rupture", "after_relearning"},
     "rmse_est_rad": {same keys}, "false_alarms_before_rupture"}

and beyond it "control_errors_rad" (each target's error per phase) and "eval_targets_rad" (those
targets' θ_ref, in the same order); "learner" (its sample counts at the end: learned after a
clean anomaly report, learned unchecked, dropped because their frame was flagged or over the
detector's gate, still waiting; updates; resets), null when the learner did not answer;
"controller" (``use_rupture`` and ``tension_bound`` from its status; null without one);
"detection", the margin: each muscle's highest d_j before the rupture and from it until the
first alarm, d_j at that alarm, how long after the rupture the cut muscle was flagged (by its
own alarm, or by a first one on a synergist found working), the threshold and the muscle numbers
in d's order.
"""

from __future__ import annotations

from typing import Any

from experiments.harness.plan import EVAL_PHASES, ScenarioPlan
from experiments.harness.recorder import Recorder
from schemas.messages import SnapshotList, Status

KEYS = EVAL_PHASES
LEARNER_COUNTS = (
    "samples",
    "samples_unchecked",
    "samples_dropped",
    "samples_gated",
    "samples_waiting",
    "updates",
    "resets",
)


def build_summary(
    record: Recorder, statuses: dict[str, Status | None], snapshots: SnapshotList | None
) -> dict[str, Any]:
    rup = record.plan.rupture
    events = [e.as_dict() for e in record.timeline.sorted()]
    if snapshots is not None:
        for s in snapshots.snapshots:
            events.append(
                {
                    "t_s": round(record.t_s(s.t_ns), 4),
                    "service": "model_store",
                    "event": "snapshot",
                    "detail": {
                        "snapshot_id": s.snapshot_id,
                        "model_version": s.model_version,
                        "reason": s.reason,
                        "r": s.r,
                    },
                }
            )
    events += _learning_events(record)
    events += _service_events(record, statuses)
    events.sort(key=lambda e: e["t_s"])
    seen = {name: (st.rupture_version if st is not None else None) for name, st in statuses.items()}
    return {
        "robot": record.robot,
        "rupture": {
            "muscle": None if rup is None else rup.muscle,
            "injected": None if rup is None else rup.kind,
            "verdict": record.verdict,
            "detected_at_s": _round(record.detected_at_s),
            "verified_at_s": _round(record.verified_at_s),
        },
        "timeline": events,
        "rupture_state_version_seen": seen,
        "rmse_control_rad": _rounded(record.book.rmse("control", KEYS)),
        "rmse_est_rad": _rounded(record.book.rmse("est", KEYS)),
        "control_errors_rad": record.book.per_target(KEYS),
        "eval_targets_rad": _eval_targets(record.plan),
        "false_alarms_before_rupture": record.false_alarms,
        "learner": _learner_counts(statuses.get("learner")),
        "controller": _controller_setup(statuses.get("controller")),
        "detection": _detection(record),
    }


def _eval_targets(plan: ScenarioPlan) -> list[list[float]]:
    """θ_ref [rad] of the evaluation targets, in the order driven (every evaluation phase
    drives the same ones)."""
    for phase in plan.phases:
        if phase.name in KEYS:
            return [[round(float(x), 4) for x in t.theta_ref_rad] for t in phase.targets]
    return []


def _detection(record: Recorder) -> dict[str, Any]:
    """The detection margin: d_j's peaks per muscle (in ``muscles`` order) around the rupture."""
    spec = record.spec
    return {
        "muscles": None if spec is None else list(spec.muscle_numbers),
        **record.margin.as_dict(),
    }


def _controller_setup(status: Status | None) -> dict[str, Any] | None:
    """Which L_control the controller ran: r-aware or not, and its tension bound."""
    if status is None:
        return None
    return {k: status.detail.get(k) for k in ("use_rupture", "tension_bound")}


def _learner_counts(status: Status | None) -> dict[str, int] | None:
    if status is None:
        return None
    return {k: int(status.detail.get(k) or 0) for k in LEARNER_COUNTS}


def _learning_events(record: Recorder) -> list[dict[str, Any]]:
    """One line per stretch of online learning: before the rupture and after the verdict."""
    cut = record.verified_at_s if record.verified_at_s is not None else float("inf")
    online = [(t, v) for t, v, origin in record.model_versions if origin == "online" and v > 1]
    out = []
    for name, part in (
        ("online_learning", [x for x in online if x[0] < cut]),
        ("relearning", [x for x in online if x[0] >= cut]),
    ):
        if part:
            out.append(
                {
                    "t_s": round(part[-1][0], 4),
                    "service": "learner",
                    "event": name,
                    "detail": {
                        "updates": len(part),
                        "from_version": part[0][1],
                        "to_version": part[-1][1],
                        "since_s": round(part[0][0], 2),
                    },
                }
            )
    return out


def _service_events(record: Recorder, statuses: dict[str, Status | None]) -> list[dict[str, Any]]:
    """Protocol steps a service keeps on its status (the verifier's authority and offsets)."""
    out = []
    for name, st in statuses.items():
        for e in [] if st is None else st.detail.get("events", []):
            out.append(
                {
                    "t_s": round(record.t_s(int(e["t_ns"])), 4),
                    "service": name,
                    "event": e["event"],
                    "detail": e.get("detail", {}),
                }
            )
    return out


def _round(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(float(x), nd)


def _rounded(d: dict[str, float | None]) -> dict[str, float | None]:
    return {k: _round(v, 5) for k, v in d.items()}
