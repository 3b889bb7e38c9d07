"""The elbow1 description (the paper's 1-DOF simulation), authored for ``build``."""

from __future__ import annotations

from typing import Any

from parts import CONTROL, CONTROL_WHY, body, muscle


def elbow1() -> dict[str, Any]:
    """The paper's 1-DOF simulation: a fixed upper arm, a loaded forearm, three muscles."""
    flex, ext = (0.04, 0.0, 0.0), (-0.04, 0.0, 0.0)
    return {
        "name": "elbow1",
        "description": (
            "1-DOF elbow: fixed upper arm, forearm (1.5 kg incl. hand load) hinged at the origin, "
            "theta = 0 hanging straight down, positive = flexion. Muscles #1 and #2 are flexors "
            "over the front of a R = 30 mm cylinder at the joint, #3 the extensor over its back "
            "(it wraps over most of the range, where the straight-line model is wrong). "
            "#2 may rupture: #1 and #3 still pull both ways." + CONTROL_WHY
        ),
        "bodies": [
            body("upper", "world", (0, 0, 0), 2.0, (0, 0, 0.14), (0, 0, 0.28)),
            body("forearm", "upper", (0, 0, 0), 1.5, (0, 0, -0.2), (0, 0, -0.3), 0.02),
        ],
        "joints": [
            {
                "name": "elbow",
                "body": "forearm",
                "axis": (0, -1, 0),
                "range_rad": (0.0, 2.4),
                "damping_nms_per_rad": 0.1,
            }
        ],
        "wraps": [
            {
                "name": "elbow_wrap",
                "body": "upper",
                "pos_m": (0, 0, 0),
                "axis": (0, 1, 0),
                "radius_m": 0.03,
            }
        ],
        "muscles": [
            muscle(
                1,
                "flexor_1",
                [("upper", (0.032, 0, 0.20)), ("forearm", (0.034, 0, -0.07))],
                [("elbow_wrap", 0, flex)],
            ),
            muscle(
                2,
                "flexor_2",
                [("upper", (0.036, 0, 0.15)), ("forearm", (0.033, 0, -0.065))],
                [("elbow_wrap", 0, flex)],
                rupturable=True,
            ),
            muscle(
                3,
                "extensor",
                [("upper", (-0.032, 0, 0.20)), ("forearm", (-0.032, 0, -0.02))],
                [("elbow_wrap", 0, ext)],
            ),
        ],
        "control": CONTROL,
        "nominal_theta_rad": [1.2],
    }
