"""The arm5 description (Musashi-like left arm), authored for ``build``.

Frames: world x forward, y left, z up; the shoulder centre is the world origin and the arm hangs
along -z at theta = 0. S-p flexes forward, S-r abducts to the left, S-y turns about the upper-arm
axis, E-p flexes the elbow, E-y turns the forearm about its axis.
"""

from __future__ import annotations

from typing import Any

from parts import CONTROL, CONTROL_WHY, body, muscle

TORSO_Y = -0.17  # torso body origin in world y; torso points are written in world coordinates


def _t(x: float, y: float, z: float) -> tuple[str, tuple[float, float, float]]:
    return ("torso", (x, y - TORSO_Y, z))


def _hinge(name: str, b: str, axis: Any, lo: float, hi: float) -> dict[str, Any]:
    return {
        "name": name,
        "body": b,
        "axis": axis,
        "range_rad": (lo, hi),
        "damping_nms_per_rad": 0.3,
        "armature_kgm2": 0.005,
    }


def arm5() -> dict[str, Any]:
    ua, fa = "upperarm", "forearm"
    front, back = (0.05, -TORSO_Y, 0.0), (-0.045, -TORSO_Y, 0.03)
    roll = (0.04, 0.0, -0.07)  # forearm front: #7, #8, #9 wrap the forearm's long axis there
    return {
        "name": "arm5",
        "description": (
            "Musashi-like left arm, 5 DOF (S-p, S-r, S-y, E-p, E-y), 10 muscles, theta = 0 "
            "hanging. #7 (biceps) is polyarticular (shoulder + elbow, over the humeral head). "
            "#8 and #9 are elbow-flexing synergists with similar moment arms; #2, #8 and #9 may "
            "rupture and every joint direction keeps muscles able to pull it without any one of "
            "them (S-p-: #5, #6; E-p+: #7 and the other synergist; E-y-: the other synergist). "
            "Wraps: #2 and #7 the humeral head, #4 and #5 the humerus (S-y rotators, R 30 mm), "
            "#7, #8 and #9 the forearm (E-y+ by #7, E-y- by #8 and #9), #10 (triceps) the elbow "
            "(R 30 mm). Ranges and masses keep most postures holdable below 250 N; the arm "
            "raised forward and sideways and turned out needs more in #5." + CONTROL_WHY
        ),
        "bodies": [
            body("torso", "world", (0, TORSO_Y, 0), 8.0, (0, 0, -0.2), (0, 0, -0.4), 0.05),
            body("shoulder_p", "world", (0, 0, 0), 0.1, (0, 0, 0), (0, 0.02, 0), 0.03),
            body("shoulder_r", "shoulder_p", (0, 0, 0), 0.1, (0, 0, 0), (0, 0, -0.02), 0.03),
            body(ua, "shoulder_r", (0, 0, 0), 0.9, (0, 0, -0.14), (0, 0, -0.28), 0.025),
            body("elbow_link", ua, (0, 0, -0.28), 0.05, (0, 0, 0), (0, 0.01, 0), 0.02),
            body(fa, "elbow_link", (0, 0, 0), 0.8, (0, 0, -0.12), (0, 0, -0.26), 0.02),
        ],
        "joints": [
            _hinge("S-p", "shoulder_p", (0, -1, 0), -0.4, 0.9),
            _hinge("S-r", "shoulder_r", (1, 0, 0), 0.0, 1.0),
            _hinge("S-y", ua, (0, 0, 1), -0.45, 0.45),
            _hinge("E-p", "elbow_link", (0, -1, 0), 0.0, 2.0),
            _hinge("E-y", fa, (0, 0, 1), -0.6, 0.6),
        ],
        "wraps": [
            {
                "name": "humeral_head",
                "body": "torso",
                "pos_m": (0, -TORSO_Y, 0),
                "axis": (0, 1, 0),
                "radius_m": 0.035,
            },
            {
                "name": "humerus_roll",
                "body": ua,
                "pos_m": (0, 0, -0.07),
                "axis": (0, 0, 1),
                "radius_m": 0.03,
            },
            {
                "name": "forearm_roll",
                "body": fa,
                "pos_m": (0, 0, -0.07),
                "axis": (0, 0, 1),
                "radius_m": 0.025,
            },
            {
                "name": "elbow_wrap",
                "body": ua,
                "pos_m": (0, 0, -0.28),
                "axis": (0, 1, 0),
                "radius_m": 0.03,
            },
        ],
        "muscles": [
            muscle(1, "anterior_deltoid", [_t(0.06, 0.03, 0.05), (ua, (0.035, -0.01, -0.12))]),
            muscle(
                2,
                "posterior_deltoid",
                [_t(-0.06, 0.03, 0.05), (ua, (-0.035, 0.02, -0.12))],
                [("humeral_head", 0, back)],
                rupturable=True,
            ),
            muscle(3, "lateral_deltoid", [_t(0.0, 0.08, 0.05), (ua, (0.012, 0.035, -0.12))]),
            muscle(
                4,
                "pectoralis",
                [_t(0.07, -0.10, -0.05), (ua, (-0.0135, 0.0334, -0.08))],
                [("humerus_roll", 0, (0.045, 0.0, -0.08))],
            ),
            muscle(
                5,
                "infraspinatus",
                [_t(-0.08, -0.05, 0.0), (ua, (0.0135, 0.0334, -0.06))],
                [("humerus_roll", 0, (-0.045, 0.0, -0.06))],
            ),
            muscle(6, "latissimus", [_t(-0.12, -0.10, -0.22), (ua, (0.0, -0.025, -0.12))]),
            muscle(
                7,
                "biceps",
                [_t(0.04, 0.0, 0.05), (ua, (0.02, 0.04, -0.22)), (fa, (0.0, -0.03, -0.07))],
                [("humeral_head", 0, front), ("forearm_roll", 1, roll)],
            ),
            muscle(
                8,
                "brachialis",
                [(ua, (0.01, -0.04, -0.23)), (fa, (0.0, 0.03, -0.04))],
                [("forearm_roll", 0, roll)],
                rupturable=True,
            ),
            muscle(
                9,
                "brachioradialis",
                [(ua, (0.012, -0.045, -0.24)), (fa, (0.0, 0.03, -0.045))],
                [("forearm_roll", 0, roll)],
                rupturable=True,
            ),
            muscle(
                10,
                "triceps",
                [(ua, (-0.03, 0.0, -0.10)), (fa, (-0.034, 0.0, -0.02))],
                [("elbow_wrap", 0, (-0.04, 0.0, -0.28))],
            ),
        ],
        "control": CONTROL,
        "nominal_theta_rad": [0.3, 0.3, 0.0, 1.0, 0.0],
    }
