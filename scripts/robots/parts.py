"""Building blocks of the shipped robot descriptions: control constants, bodies, muscles.

Control constants, shared by both robots and chosen for the paper's network units:
- K_stiff = 5 N/mm: a 30 mm length error (the size of the straight-line model's error) changes
  tension by 150 N, still inside 0-200 N (unit N/200) instead of saturating.
- f_bias = 15 N: keeps every wire taut (the elastic element is stiff enough at 15 N that the dead
  band never opens in motion) while staying small against the 200 N scale.
- tension_max = 300 N: head-room above the working range; the elastic element is ~24 mm
  stretched there.
- dl_verify_pull = 20 mm (the paper: 10 mm): the pull must first take up the loop's own
  compliance (1/K = 0.2 mm/N) and the joint's give (the other muscles' loops); 20 mm raises an
  intact muscle's tension by ~15-50 N on these twins, a ruptured one's by 0.
- lengths within +-150 mm of 0 over the joint ranges (unit mm/100); l_ref accepted in +-200 mm.
"""

from __future__ import annotations

import math
from typing import Any

CONTROL: dict[str, Any] = {
    "k_stiff_n_per_mm": 5.0,
    "f_bias_n": 15.0,
    "tension_max_n": 300.0,
    "length_range_mm": (-200.0, 200.0),
    "length_rate_max_mm_per_s": 400.0,
    "dl_verify_max_mm": 100.0,
    "dl_verify_pull_mm": 20.0,
    "df_verify_thre_n": 10.0,
    "dl_verify_thre_mm": 30.0,
    "period_s": 0.01,
    "timestep_s": 0.001,
}
CONTROL_WHY = (
    " Control: K_stiff 5 N/mm, so a 30 mm length error (the straight-line model's size) is "
    "150 N, inside the 0-200 N network scale; f_bias 15 N keeps every wire taut; f_send clipped "
    "at 300 N; l within +-150 mm of 0 over the ranges (l = 0 at the nominal posture under "
    "f_bias); over-wind limit 100 mm; pull test 20 mm (the paper's 10 mm hardly loads a "
    "muscle through these loops' compliance), 10 N rise = working."
)
ELASTIC = {"k1_n_per_m": 2000.0, "k2_n_per_m2": 4.0e5}  # 100 N at 13.5 mm, 200 N at 20 mm


def body(
    name: str, parent: str, pos: Any, mass: float, com: Any, to: Any, r: float = 0.025
) -> dict[str, Any]:
    # slender-rod inertia about the CoM, for a link of length |to|
    length = math.dist((0, 0, 0), to)
    i_t = mass * length**2 / 12.0 + 1e-4
    return {
        "name": name,
        "parent": parent,
        "pos_m": pos,
        "mass_kg": mass,
        "com_m": com,
        "inertia_kgm2": (i_t, i_t, 1e-4 + mass * r * r / 2),
        "visual_to_m": to,
        "visual_radius_m": r,
    }


def muscle(
    number: int,
    name: str,
    points: list[tuple[str, Any]],
    wraps: Any = (),
    rupturable: bool = False,
    friction_n: float = 1.0,
) -> dict[str, Any]:
    return {
        "number": number,
        "name": name,
        "rupturable": rupturable,
        "routing_friction_n": friction_n,
        "points": [{"body": b, "pos_m": p} for b, p in points],
        "wraps": [{"wrap": w, "after_point": k, "sidesite_m": s} for w, k, s in wraps],
        "elastic": ELASTIC,
        "length_origin_mm": 0.0,
    }
