"""The one conversion of a measurement (physical units, numpy) into the bus's ``SensorFrame``."""

from __future__ import annotations

from typing import Literal

import numpy as np

from schemas.messages import SensorFrame

Source = Literal["sim", "hw", "replay"]


def sensor_frame(
    robot: str,
    seq: int,
    t_ns: int,
    theta_rad: np.ndarray | None,
    tension_n: np.ndarray,
    length_mm: np.ndarray,
    source: Source,
    epoch_ns: int = 0,
) -> SensorFrame:
    """A frame of what the robot measured; ``theta_rad`` None where joints are not measured;
    ``epoch_ns`` is when the gateway sending it started (its seq count starts there)."""
    theta = None if theta_rad is None else [float(x) for x in np.asarray(theta_rad).reshape(-1)]
    return SensorFrame(
        robot=robot,
        seq=int(seq),
        t_ns=int(t_ns),
        theta_rad=theta,
        tension_n=[float(x) for x in np.asarray(tension_n).reshape(-1)],
        length_mm=[float(x) for x in np.asarray(length_mm).reshape(-1)],
        source=source,
        epoch_ns=int(epoch_ns),
    )
