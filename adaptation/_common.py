"""Small shared helpers for the laws: input checks and window lengths."""

from __future__ import annotations

import math

import numpy as np


def window_ticks(window_s: float, dt: float) -> int:
    """Number of ticks in a window of ``window_s`` s at tick length ``dt`` s (at least 1)."""
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite positive tick length in s, got {dt}")
    if not (math.isfinite(window_s) and window_s > 0):
        raise ValueError(f"window must be a finite positive length in s, got {window_s}")
    return max(1, round(window_s / dt))


def finite_array(x: object, name: str, *, ndim: int | None = 1, allow_empty: bool = False):
    """``x`` as a float64 array; ValueError if it is empty (unless allowed) or not finite."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric: {exc}") from None
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if arr.size == 0 and not allow_empty:
        raise ValueError(f"{name} is empty")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def check_finite(value: float, name: str, *, lo: float = -math.inf, hi: float = math.inf) -> float:
    """``value`` as a float in [lo, hi]; ValueError on NaN, inf or out of range."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    if not lo <= v <= hi:
        raise ValueError(f"{name} = {v} is outside [{lo}, {hi}]")
    return v


def check_int(value: object, name: str, *, lo: int = 1, hi: int = 1_000_000) -> int:
    """``value`` as an int in [lo, hi]; ValueError for NaN, inf, fractions, non-numbers.

    The default upper bound keeps a mistyped count (sub-steps, joints, nodes) from
    allocating without limit.
    """
    try:
        v = int(value)  # type: ignore[call-overload]
        ok = v == value
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok or not lo <= v <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return v
