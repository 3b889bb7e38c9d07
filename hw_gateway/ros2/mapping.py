"""The one place where ROS-side messages (SI units) become gateway arrays (rad, N, mm) and back.

On the ROS side a muscle's length is in metres and its tension in newtons (sensor_msgs/JointState
``position`` and ``effort``, one entry per muscle name); joint angles are radians; length targets
are metres. The gateway speaks mm, N and rad. Every incoming message is checked against the
RobotSpec before it is used; anything wrong raises a ``RobotInputError`` subclass that names the
problem, and nothing of that message is acted on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hw_gateway.ros2.cdr import JointStateData
from schemas.robot import RobotSpec

MM_PER_M = 1000.0


class RobotInputError(ValueError):
    """Bad data from the robot side. ``str()`` starts with the error's name."""

    def __init__(self, topic: str, detail: str) -> None:
        self.topic, self.detail = topic, detail
        super().__init__(f"{type(self).__name__} on {topic}: {detail}")


class UnknownNamesError(RobotInputError):
    """The message names muscles or joints the RobotSpec does not have."""


class MissingNamesError(RobotInputError):
    """The message lacks muscles or joints the RobotSpec has (wrong count)."""


class WrongLengthError(RobotInputError):
    """An array's length does not match the names (or the robot)."""


class NonFiniteError(RobotInputError):
    """NaN or infinity in a value the gateway would use."""


class StaleDataError(RobotInputError):
    """No fresh message: the last one is too old, or the stream went backwards."""


class DescriptionMismatchError(RobotInputError):
    """The robot's description (muscle names, count, message type) differs from the RobotSpec."""


class ForeignSourceError(RobotInputError):
    """A frame from a publisher other than the robot that was checked at activation."""


class UndecodableError(RobotInputError):
    """The payload is not a CDR message of the configured type."""


@dataclass(frozen=True)
class MuscleState:
    length_mm: np.ndarray
    tension_n: np.ndarray


def _order(topic: str, names: tuple[str, ...], expected: list[str]) -> np.ndarray:
    """Indices that reorder the message's entries into RobotSpec order."""
    if len(set(names)) != len(names):
        raise UnknownNamesError(topic, f"duplicate names in {list(names)}")
    unknown = sorted(set(names) - set(expected))
    if unknown:
        raise UnknownNamesError(topic, f"{unknown} not in the robot's {expected}")
    missing = [n for n in expected if n not in names]
    if missing:
        raise MissingNamesError(topic, f"{missing} absent; got {len(names)} of {len(expected)}")
    where = {n: i for i, n in enumerate(names)}
    return np.array([where[n] for n in expected], dtype=int)


def _field(topic: str, msg: JointStateData, field: str, n: int) -> np.ndarray:
    arr = np.asarray(getattr(msg, field), dtype=float)
    if arr.shape != (n,):
        raise WrongLengthError(topic, f"{field} has {arr.size} values for {n} names")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(topic, f"{field} holds {arr.tolist()}")
    return arr


def muscle_state_from_ros(topic: str, msg: JointStateData, spec: RobotSpec) -> MuscleState:
    """JointState over muscles (position = length [m], effort = tension [N]) -> mm and N."""
    idx = _order(topic, msg.name, spec.muscle_names)
    n = len(msg.name)
    length_m = _field(topic, msg, "position", n)[idx]
    tension_n = _field(topic, msg, "effort", n)[idx]
    return MuscleState(length_m * MM_PER_M, tension_n)


def joint_angles_from_ros(topic: str, msg: JointStateData, spec: RobotSpec) -> np.ndarray:
    """JointState over joints (position = angle [rad]) -> rad, in RobotSpec order."""
    idx = _order(topic, msg.name, spec.joint_names)
    angles: np.ndarray = _field(topic, msg, "position", len(msg.name))[idx]
    return angles


def length_targets_to_ros(l_ref_mm: np.ndarray) -> np.ndarray:
    """Length targets [mm] in RobotSpec order -> metres."""
    return np.asarray(l_ref_mm, dtype=float) / MM_PER_M


def length_targets_from_ros(topic: str, data_m: np.ndarray, spec: RobotSpec) -> np.ndarray:
    """A received length-target array [m] (robot side of the emulator) -> mm, checked."""
    arr = np.asarray(data_m, dtype=float)
    if arr.shape != (spec.M,):
        raise WrongLengthError(topic, f"{arr.size} length targets for {spec.M} muscles")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(topic, f"length targets hold {arr.tolist()}")
    return arr * MM_PER_M


def muscle_state_to_ros(
    length_mm: np.ndarray, tension_n: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """mm and N -> (position [m], effort [N]) for a muscle JointState."""
    return np.asarray(length_mm, dtype=float) / MM_PER_M, np.asarray(tension_n, dtype=float)
