"""A synthetic, geometrically plain robot description of any size, for tests of bus plumbing.

It validates as a ``RobotSpec`` but is not meant to be simulated faithfully: use the shipped
robots (``schemas.robots.load_robot``) for anything physical.
"""

from __future__ import annotations

from schemas.robot import RobotSpec


def toy_robot(n_joints: int = 1, n_muscles: int = 3, name: str = "toy") -> RobotSpec:
    """A chain of ``n_joints`` hinges with ``n_muscles`` one-segment muscles (#2 is rupturable)."""
    bodies = [
        {
            "name": f"link{i}",
            "parent": "world" if i == 0 else f"link{i - 1}",
            "pos_m": (0.0, 0.0, 0.0) if i == 0 else (0.0, 0.0, -0.3),
            "mass_kg": 1.0,
            "com_m": (0.0, 0.0, -0.15),
            "inertia_kgm2": (0.01, 0.01, 0.001),
            "visual_to_m": (0.0, 0.0, -0.3),
        }
        for i in range(n_joints)
    ]
    joints = [
        {"name": f"j{i}", "body": f"link{i}", "axis": (0.0, 1.0, 0.0), "range_rad": (-1.5, 1.5)}
        for i in range(n_joints)
    ]
    muscles = [
        {
            "number": k + 1,
            "name": f"m{k + 1}",
            "points": [
                {"body": "world", "pos_m": (0.05 * (k % 2 * 2 - 1), 0.0, 0.05)},
                {"body": f"link{k % n_joints}", "pos_m": (0.0, 0.0, -0.1)},
            ],
            "elastic": {"k1_n_per_m": 5000.0, "k2_n_per_m2": 1.0e5},
            "rupturable": k == 1,
            "length_origin_mm": 0.0,
        }
        for k in range(n_muscles)
    ]
    control = {
        "k_stiff_n_per_mm": 2.0,
        "f_bias_n": 5.0,
        "tension_max_n": 200.0,
        "length_range_mm": (0.0, 400.0),
        "length_rate_max_mm_per_s": 500.0,
    }
    return RobotSpec.model_validate(
        {"name": name, "bodies": bodies, "joints": joints, "muscles": muscles, "control": control}
    )
