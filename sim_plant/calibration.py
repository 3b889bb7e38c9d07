"""Encoder calibration of a robot description: each ``length_origin_mm`` from the twin's routes.

A description's muscle lengths read l = route − stretch − ``length_origin_mm``; the shipped ones
zero every encoder at the rest posture under f_bias. The wrapped route length needs the MuJoCo
twin (``RouteProbe``), so this lives in sim_plant: the robot build script and the experiments that
change f_bias call it.
"""

from __future__ import annotations

from typing import Any

from robot.postures import rest_posture
from schemas.robot import RobotSpec
from sim_plant.model import RouteProbe


def calibrate(raw: dict[str, Any]) -> RobotSpec:
    """Set each length_origin_mm so l = 0 mm at the nominal posture under f_bias."""
    spec = RobotSpec.model_validate(raw)
    nominal = rest_posture(spec)[None, :]
    route = RouteProbe(spec).route_lengths_mm(nominal)[0]
    for m, r in zip(raw["muscles"], route, strict=True):
        stretch = spec.muscles[m["number"] - 1].elastic.stretch_m(spec.control.f_bias_n) * 1000.0
        m["length_origin_mm"] = round(float(r - stretch), 9)
    return RobotSpec.model_validate(raw)
