"""Rupture-state transitions: which muscles broke, or were repaired, from one state to the next.

Learner, detector and model-store all ask the same question of a new ``RuptureState``: did the
robot change (a muscle became (a)/(b), or one of those became intact again)? Then every sample
taken before describes another robot.
"""

from __future__ import annotations

from schemas.messages import RuptureState

BROKEN = ("a", "b")


def _transitions(old: RuptureState | None, new: RuptureState) -> list[tuple[int, str, str]]:
    """(index, state before, state after) per muscle; no ``old`` reads as all intact."""
    before = old.states if old is not None else ["intact"] * len(new.states)
    return [(i, a, b) for i, (a, b) in enumerate(zip(before, new.states, strict=True))]


def new_breaks(old: RuptureState | None, new: RuptureState) -> list[int]:
    """Indices whose state became (a) or (b) from ``old`` to ``new``."""
    return [i for i, a, b in _transitions(old, new) if b in BROKEN and a != b]


def repairs(old: RuptureState | None, new: RuptureState) -> list[int]:
    """Indices that were (a) or (b) in ``old`` and are intact in ``new`` (a muscle repaired)."""
    return [i for i, a, b in _transitions(old, new) if a in BROKEN and b == "intact"]


def robot_changed(old: RuptureState | None, new: RuptureState) -> bool:
    """A muscle broke or was repaired: samples taken before describe another robot."""
    return bool(new_breaks(old, new) or repairs(old, new))
