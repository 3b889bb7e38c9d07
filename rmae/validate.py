"""Input checks shared by every public function: shape, finiteness, the rupture vector."""

from __future__ import annotations

import numpy as np

from rmae.errors import RmaeInputError


def vector(name: str, value: object, size: int) -> np.ndarray:
    """``value`` as a finite float64 vector of length ``size``."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise RmaeInputError(f"{name}: not numeric ({exc})") from None
    if arr.shape != (size,):
        raise RmaeInputError(f"{name}: expected shape ({size},), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise RmaeInputError(f"{name}: contains NaN or inf: {arr}")
    return arr


def batch(name: str, value: object, size: int) -> tuple[np.ndarray, bool]:
    """``value`` as a finite (B, size) array; also says whether a single vector was given."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise RmaeInputError(f"{name}: not numeric ({exc})") from None
    single = arr.ndim == 1
    if single:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != size or arr.shape[0] == 0:
        raise RmaeInputError(f"{name}: expected shape ({size},) or (B, {size}), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise RmaeInputError(f"{name}: contains NaN or inf")
    return arr, single


def same_rows(**arrays: np.ndarray) -> int:
    rows = {k: a.shape[0] for k, a in arrays.items()}
    if len(set(rows.values())) != 1:
        raise RmaeInputError(f"batch sizes differ: {rows}")
    return int(next(iter(rows.values())))


def rupture(r: object, m: int) -> np.ndarray:
    """The rupture vector as float32 of shape (M,), values exactly 0 (ruptured) or 1 (intact)."""
    if r is None:
        return np.ones(m, dtype=np.float32)
    try:
        arr = np.asarray(r, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise RmaeInputError(f"r: not numeric ({exc})") from None
    if arr.shape != (m,):
        raise RmaeInputError(f"r: expected shape ({m},), got {arr.shape}")
    if not ((arr == 0.0) | (arr == 1.0)).all():
        raise RmaeInputError(f"r: values must be 0 (ruptured) or 1 (intact), got {arr}")
    if not arr.any():
        raise RmaeInputError("r: every muscle is marked ruptured")
    return arr.astype(np.float32)


def positive(name: str, value: float) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        raise RmaeInputError(f"{name}: must be a finite positive number, got {value}")
    return v


def non_negative(name: str, value: float) -> float:
    v = float(value)
    if not np.isfinite(v) or v < 0.0:
        raise RmaeInputError(f"{name}: must be finite and >= 0, got {value}")
    return v


def count(name: str, value: int, minimum: int = 1) -> int:
    if isinstance(value, bool) or int(value) != value or int(value) < minimum:
        raise RmaeInputError(f"{name}: must be an integer >= {minimum}, got {value}")
    return int(value)
